//! The process's rayon pool as the entry points build it: one worker per allowed CPU, each pinned to its
//! own. Alone in its binary, so that nothing builds rayon's global pool before the test does.

use env::threads::{allowed_cpus, configure_global_pool, pins_by_default, ThreadPlacement, PIN_THREADS_VARIABLE};

#[test]
fn the_global_pool_has_one_pinned_worker_per_allowed_cpu() {
    if std::env::var(PIN_THREADS_VARIABLE).is_ok() || std::env::var("RAYON_NUM_THREADS").is_ok() {
        return; // the caller chose the pool; the default is what this test checks
    }
    let placement = configure_global_pool().expect("no invalid variable set");
    let cpus = allowed_cpus();
    if !pins_by_default() {
        assert_eq!(placement, ThreadPlacement::Free, "one CPU, or a quota of fewer than {}", cpus.len());
        return;
    }
    assert_eq!(placement, ThreadPlacement::Pinned { cpus: cpus.clone() });
    assert_eq!(rayon::current_num_threads(), cpus.len());
    // Each worker reports the CPUs it may run on: its own one only.
    let seen: Vec<Vec<usize>> = rayon::broadcast(|_| allowed_cpus());
    for (worker, own) in seen.iter().enumerate() {
        assert_eq!(own, &vec![cpus[worker]], "worker {worker}");
    }
    assert_eq!(configure_global_pool(), Ok(placement), "a second call gives the first answer");
}

/// Each case in a process of its own (the global pool is built once per process): this test binary
/// run again, filtered to `placement_probe`, with the variables set.
#[test]
fn the_variables_choose_the_placement() {
    let cpus = allowed_cpus();
    let probe = |vars: &[(&str, &str)]| {
        let mut command = std::process::Command::new(std::env::current_exe().expect("the test binary"));
        command.args(["placement_probe", "--exact", "--nocapture", "--include-ignored"]);
        command.env_remove(PIN_THREADS_VARIABLE).env_remove("RAYON_NUM_THREADS");
        let output = command.envs(vars.iter().copied()).output().expect("the test binary runs");
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        stdout.lines().find_map(|l| l.strip_prefix("placement: ").map(str::to_owned)).unwrap_or(stdout)
    };
    let pinned = if pins_by_default() { ThreadPlacement::Pinned { cpus } } else { ThreadPlacement::Free };
    let (pinned, free) = (format!("{pinned:?}"), format!("{:?}", ThreadPlacement::Free));
    assert_eq!(probe(&[]), pinned);
    assert_eq!(probe(&[(PIN_THREADS_VARIABLE, "1")]), pinned);
    assert_eq!(probe(&[(PIN_THREADS_VARIABLE, "0")]), free);
    assert_eq!(probe(&[("RAYON_NUM_THREADS", "1")]), free, "one worker for several CPUs is not pinned");
    let error = probe(&[(PIN_THREADS_VARIABLE, "yes")]);
    assert_eq!(error, "error: environment variable LANECHANGE_PIN_THREADS must be 0 or 1, got \"yes\"");
}

/// Prints the placement this process gets; run by `the_variables_choose_the_placement` only.
#[test]
#[ignore = "a probe run by the_variables_choose_the_placement in a process of its own"]
fn placement_probe() {
    match configure_global_pool() {
        Ok(placement) => println!("placement: {placement:?}"),
        Err(e) => println!("placement: error: {e}"),
    }
}
