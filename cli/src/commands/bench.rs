//! `lanechange bench`: medians (and p99s) of the hot paths on this machine, both QP backends side by side
//! in the same run so that their ratio is honest.

use std::time::Instant;

use clap::Args;
use controller::{ControlInput, Mpc, MpcConfig, MpcRequest, QpBackendKind, VehicleState};
use env::agent::{AgentEnvConfig, AutoresetMode, BatchAgentEnv};
use env::evaluation::{mean, percentile};
use env::{DriverKind, DriverRegistry, SimConfig, Simulation};
use predictor::{GruPredictor, LaneLayout};
use serde::Serialize;

use crate::commands::paper::{run_paper, PredictorChoice};
use crate::progress;

#[derive(Args)]
pub struct BenchArgs {
    /// Timed repetitions per measurement, 10 ..= 1,000,000.
    #[arg(long, default_value_t = 3000, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(10..=1_000_000))]
    repetitions: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// First seed of the closed-loop episodes (seeds `SEED..SEED + max(2, repetitions / 50)`); the
    /// default 0..59 is what the backend was tuned on, 10000 a held-out range.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Medians (and 99th percentiles) on this machine, microseconds; `mpc_*` without suffix use the default
/// (condensed) backend, `*_clarabel` the clarabel backend on the same episodes. `mpc_ev_us` / `mpc_tv_us`
/// are the calls of closed-loop episodes (GRU-MPC EV against the TV-MPC, seeds from
/// `closed_loop_first_seed`, 50 steps each, the solve time `MpcSolution::solve_time_us`); `mpc_*_paper_*`
/// cycle through the paper scenario's 11 requests, the hardest sequence for a warm start (the GRU's
/// predictions jump at every step).
#[derive(Serialize)]
struct BenchResult {
    closed_loop_episodes: usize,
    closed_loop_first_seed: u64,
    mpc_ev_paper_us: f64,
    mpc_ev_paper_us_clarabel: f64,
    mpc_tv_paper_us: f64,
    mpc_tv_paper_us_clarabel: f64,
    mpc_ev_us: f64,
    mpc_ev_p99_us: f64,
    mpc_tv_us: f64,
    mpc_tv_p99_us: f64,
    mpc_ev_us_clarabel: f64,
    mpc_ev_p99_us_clarabel: f64,
    mpc_tv_us_clarabel: f64,
    mpc_tv_p99_us_clarabel: f64,
    /// Solver iterations (dual active-set + interior-point iterations) per closed-loop EV call with the
    /// default backend, warm-started (default) and with `solver.condensed.warm_start = false`.
    mpc_ev_iterations_mean: f64,
    mpc_ev_iterations_mean_cold: f64,
    /// Share of the closed-loop calls (condensed backend, warm-started) in which a QP pass went past the
    /// dual active-set method to the interior point, percent.
    mpc_ev_interior_point_percent: f64,
    mpc_tv_interior_point_percent: f64,
    sim_step_us: f64,
    sim_steps_per_s: f64,
    sim_step_us_clarabel: f64,
    /// A whole simulation step with `game_mpc` driving both vehicles (two iterated best responses of up
    /// to `game.max_rounds` rounds of two MPC solves each), median and 99th percentile over the
    /// closed-loop episodes' steps.
    game_step_us: f64,
    game_step_p99_us: f64,
    /// One step of a 64-environment `BatchAgentEnv` (default config: agent EV, TV-MPC; zero actions,
    /// autoreset) per environment, on a rayon pool of 1 and of 2 threads placed by the scheduler, and
    /// their ratio; then on 2 threads pinned one per CPU (the pool the entry points build).
    batch64_step_us_per_env_1_thread: f64,
    batch64_step_us_per_env_2_threads: f64,
    batch64_speedup_2_over_1: f64,
    batch64_step_us_per_env_2_pinned_threads: f64,
    batch64_speedup_2_pinned_over_1: f64,
    /// [`BATCH_PAUSE`], milliseconds: what the paused measurements wait (recorded so that the Python
    /// bench's paused steps can be checked to wait as long).
    batch_pause_ms: f64,
    /// The same with a [`BATCH_PAUSE`] before every step (not counted), in which the workers fall asleep:
    /// 1 thread, 2 placed by the scheduler, 2 pinned, and the two ratios.
    batch64_paused_step_us_per_env_1_thread: f64,
    batch64_paused_step_us_per_env_2_threads: f64,
    batch64_paused_step_us_per_env_2_pinned_threads: f64,
    batch64_paused_speedup_2_over_1: f64,
    batch64_paused_speedup_2_pinned_over_1: f64,
    /// Two independent 32-environment batches on two OS threads at once, per environment, and the 1-thread
    /// time over it: what two cores give work that shares nothing on this machine.
    batch64_step_us_per_env_two_independent_halves: f64,
    batch64_speedup_two_independent_halves_over_1: f64,
    /// The kernels the GRU chose at run time on this CPU (`avx512`, `avx2_fma` or `portable`).
    gru_kernels: &'static str,
    /// One GRU prediction (pure Rust, shipped model, mirror-averaged: two network passes), on the
    /// run-time kernels.
    gru_us: f64,
    /// 64 GRU predictions at once, per prediction, on one thread.
    gru_batch64_us_per_sample: f64,
    /// The same batch split over a rayon pool of 2 threads placed by the scheduler
    /// (`GruPredictor::predict_batch` splits over the pool it runs in), per prediction, and the 1-thread
    /// time over it; then on 2 threads pinned one per CPU. Each batch runs after a [`BATCH_PAUSE`] (as the
    /// paused batch steps).
    gru_batch64_2_threads_us_per_sample: f64,
    gru_batch64_speedup_2_over_1: f64,
    gru_batch64_2_pinned_threads_us_per_sample: f64,
    gru_batch64_speedup_2_pinned_over_1: f64,
    /// The same two on the portable kernels, interleaved with the run-time ones.
    gru_portable_us: f64,
    gru_portable_batch64_us_per_sample: f64,
    repetitions: usize,
}

fn median(v: &[f64]) -> f64 {
    percentile(v, 0.5)
}

/// Times `reps` MPC calls cycling through `requests` (a closed-loop sequence, so warm starts see what
/// they see in a simulation, including the jump back to the first step).
fn time_mpc(
    config: &MpcConfig,
    backend: QpBackendKind,
    requests: &[(VehicleState, Option<&[[f64; 2]]>)],
    reps: usize,
) -> anyhow::Result<Vec<f64>> {
    let mut config = config.clone();
    config.solver.backend = backend;
    let mut mpc = Mpc::new(config)?;
    let mut times = Vec::with_capacity(reps);
    for i in 0..reps {
        let (state, tv) = requests[i % requests.len()];
        let request = MpcRequest::new(state, 7.875, 20.0);
        let request = match tv {
            Some(tv) => request.with_tv_positions(tv),
            None => request,
        };
        let t = Instant::now();
        mpc.solve(&request)?;
        times.push(microseconds(t.elapsed()));
    }
    Ok(times)
}

/// Solve times (microseconds) of the EV- and TV-MPC calls, the EV calls' solver iterations, and per call
/// whether a QP pass reached the condensed backend's interior point (1) or not (0).
#[derive(Debug)]
struct ClosedLoopCalls {
    ev_us: Vec<f64>,
    tv_us: Vec<f64>,
    ev_iterations: Vec<f64>,
    ev_interior_point: Vec<f64>,
    tv_interior_point: Vec<f64>,
}

/// The MPC calls of closed-loop episodes (GRU-MPC EV, TV-MPC) of `seeds`.
fn closed_loop_calls(config: SimConfig, seeds: &[u64]) -> anyhow::Result<ClosedLoopCalls> {
    let mut sim = Simulation::with_drivers(config, DriverKind::GruMpc, DriverKind::Mpc)?;
    let mut calls = ClosedLoopCalls {
        ev_us: Vec::new(),
        tv_us: Vec::new(),
        ev_iterations: Vec::new(),
        ev_interior_point: Vec::new(),
        tv_interior_point: Vec::new(),
    };
    let reached = |m: &env::MpcStats| f64::from(u8::from(m.interior_point_passes > 0));
    for &seed in seeds {
        sim.reset(Some(seed))?;
        while !sim.is_terminated() && sim.steps_taken() < 50 {
            let record = sim.step(None, None)?;
            if let Some(ev) = record.ev_mpc {
                calls.ev_us.push(ev.solve_time_us);
                calls.ev_iterations.push(ev.iterations as f64);
                calls.ev_interior_point.push(reached(&ev));
            }
            if let Some(tv) = record.tv_mpc {
                calls.tv_us.push(tv.solve_time_us);
                calls.tv_interior_point.push(reached(&tv));
            }
        }
    }
    Ok(calls)
}

/// Wall times (microseconds) of whole simulation steps with the game driver on both vehicles (each runs
/// its iterated best response) over closed-loop episodes of `seeds`.
fn time_game_steps(config: SimConfig, seeds: &[u64]) -> anyhow::Result<Vec<f64>> {
    let mut sim = Simulation::with_drivers(config, DriverKind::GameMpc, DriverKind::GameMpc)?;
    let mut times = Vec::new();
    for &seed in seeds {
        sim.reset(Some(seed))?;
        while !sim.is_terminated() && sim.steps_taken() < 50 {
            let t = Instant::now();
            sim.step(None, None)?;
            times.push(microseconds(t.elapsed()));
        }
    }
    Ok(times)
}

/// Whole nanoseconds as microseconds, so the JSON shows `21.557`, not `21.557000000000002`.
fn microseconds(d: std::time::Duration) -> f64 {
    d.as_nanos() as f64 / 1e3
}

/// Times `reps` simulation steps (TV driven by its MPC, a fixed EV action), resetting every 50 steps.
fn time_simulation(config: SimConfig, reps: usize) -> anyhow::Result<Vec<f64>> {
    let mut sim = Simulation::with_drivers(config, DriverKind::External, DriverKind::Mpc)?;
    let mut episode = 0;
    sim.reset(Some(episode))?;
    let ev_action = Some(ControlInput::new(0.0, 0.0));
    let mut step_times = Vec::with_capacity(reps);
    for _ in 0..reps {
        if sim.is_terminated() || sim.steps_taken() >= 50 {
            episode += 1;
            sim.reset(Some(episode))?;
        }
        let t = Instant::now();
        sim.step(ev_action, None)?;
        step_times.push(microseconds(t.elapsed()));
    }
    Ok(step_times)
}

/// A rayon pool of `threads` workers placed by the scheduler.
fn pool(threads: usize) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build()
}

/// A rayon pool of `threads` workers pinned one per allowed CPU, as the entry points' pool is.
fn pinned_pool(threads: usize) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    env::threads::pinned_pool_builder(env::threads::allowed_cpus()).num_threads(threads).build()
}

/// Per-environment times of 64-environment batch steps, medians over rounds (see [`time_batch`]).
struct BatchTimes {
    one_thread: f64,
    two_threads: f64,
    two_pinned_threads: f64,
    two_independent_halves: f64,
    /// With [`BATCH_PAUSE`] before every step, the pause not counted: 1 thread, 2 free, 2 pinned.
    paused: [f64; 3],
}

/// The pause before every step of the paused measurement: about a policy's forward pass on a batch,
/// in which the pool's workers fall asleep.
const BATCH_PAUSE: std::time::Duration = std::time::Duration::from_millis(2);

/// Medians over `rounds` of the per-environment time of `steps` batch steps of 64 environments: on a pool
/// of 1 thread, of 2 threads placed by the scheduler and of 2 pinned one per CPU (the entry points' pool,
/// `env::threads`), and as two independent 32-environment batches stepped by two OS threads at once
/// (each on a pool of its own thread); then the three pools again with a pause before every step. The
/// halves are what two cores give work that shares nothing: a pool's distance from them is the batch's
/// own overhead (hand-off, stealing), the rest is the machine's. All interleave round by round so that
/// they see the same host.
fn time_batch(rounds: usize, steps: usize) -> anyhow::Result<BatchTimes> {
    const ENVS: usize = 64;
    let config = AgentEnvConfig::default();
    let pools = [pool(1)?, pool(2)?, pinned_pool(2)?];
    let batch_of = |n: usize| -> anyhow::Result<BatchAgentEnv> {
        let mut batch = BatchAgentEnv::new(&config, n, AutoresetMode::NextStep, &[DriverRegistry::new()])?;
        batch.reset(Some(&(0..n as u64).collect::<Vec<_>>()))?;
        Ok(batch)
    };
    let actions = vec![[0.0, 0.0]; ENVS];
    let run = |batch: &mut BatchAgentEnv, steps: usize| -> Result<(), env::EnvError> {
        (0..steps).try_for_each(|_| batch.step(&actions[..batch.num_envs()]).map(|_| ()))
    };
    let mut batch = batch_of(ENVS)?;
    let mut halves = [batch_of(ENVS / 2)?, batch_of(ENVS / 2)?];
    let half_pools = [pool(1)?, pool(1)?];
    let mut per_env: [Vec<f64>; 7] = std::array::from_fn(|_| Vec::with_capacity(rounds));
    let per_env_us = |elapsed: std::time::Duration, steps: usize| microseconds(elapsed) / (steps * ENVS) as f64;
    let paused_steps = (steps / 4).max(5);
    for _ in 0..rounds {
        for (pool, times) in pools.iter().zip(&mut per_env) {
            let t = Instant::now();
            pool.install(|| run(&mut batch, steps))?;
            times.push(per_env_us(t.elapsed(), steps));
        }
        let t = Instant::now();
        std::thread::scope(|scope| {
            let workers: Vec<_> = halves
                .iter_mut()
                .zip(&half_pools)
                .map(|(half, pool)| scope.spawn(|| pool.install(|| run(half, steps))))
                .collect();
            workers.into_iter().try_for_each(|w| w.join().expect("a bench thread does not panic"))
        })?;
        per_env[3].push(per_env_us(t.elapsed(), steps));
        for (pool, times) in pools.iter().zip(&mut per_env[4..]) {
            let mut stepping = std::time::Duration::ZERO;
            for _ in 0..paused_steps {
                std::thread::sleep(BATCH_PAUSE);
                let t = Instant::now();
                pool.install(|| run(&mut batch, 1))?;
                stepping += t.elapsed();
            }
            times.push(per_env_us(stepping, paused_steps));
        }
    }
    let [one_thread, two_threads, two_pinned_threads, two_independent_halves, p1, p2, p3] = per_env.map(|t| median(&t));
    Ok(BatchTimes { one_thread, two_threads, two_pinned_threads, two_independent_halves, paused: [p1, p2, p3] })
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let reps = args.repetitions;
    let episodes = (reps / 50).max(2);
    let seeds = super::seed_range(args.seed, episodes as u64)?;
    let bar = progress::bar(13 * reps as u64 + (reps / 16) as u64, "benchmark");
    // Realistic problem data: the states and predictions of the paper scenario, cycled.
    let paper = run_paper(SimConfig::default(), PredictorChoice::Gru, 11)?;
    let config = SimConfig::default();

    let ev_requests: Vec<_> =
        (0..paper.len()).map(|k| (paper.ev_states[k], Some(paper.tv_predictions[k].as_slice()))).collect();
    let tv_requests: Vec<_> = (0..paper.len()).map(|k| (paper.tv_states[k], None)).collect();
    let mut timings = Vec::new();
    for backend in [QpBackendKind::Condensed, QpBackendKind::Clarabel] {
        let ev_paper = time_mpc(&config.ev_mpc, backend, &ev_requests, reps)?;
        bar.inc(reps as u64);
        let tv_paper = time_mpc(&config.tv_mpc, backend, &tv_requests, reps)?;
        bar.inc(reps as u64);
        let mut sim_config = config.clone();
        sim_config.ev_mpc.solver.backend = backend;
        sim_config.tv_mpc.solver.backend = backend;
        let calls = closed_loop_calls(sim_config.clone(), &seeds)?;
        bar.inc(reps as u64);
        let sim = time_simulation(sim_config, reps)?;
        bar.inc(reps as u64);
        timings.push((calls, ev_paper, tv_paper, sim));
    }
    let mut cold = config.clone();
    cold.ev_mpc.solver.backend = QpBackendKind::Condensed;
    cold.ev_mpc.solver.condensed.warm_start = false;
    let cold_calls = closed_loop_calls(cold, &seeds)?;
    bar.inc(reps as u64);
    let game_steps = time_game_steps(config.clone(), &seeds)?;
    bar.inc(reps as u64);
    let batch_times_per_env = time_batch(7, (reps / 30).max(20))?;
    bar.inc(reps as u64);
    // GRU inference on the TV histories of the paper scenario's first step, one and 64 at a time, on the
    // run-time kernels and the portable ones, interleaved; the batch on one thread (what a core does)
    // and, on the run-time kernels, on two pinned and two placed by the scheduler, each batch after a
    // pause.
    let gru_pools = [pool(1)?, pool(2)?, pinned_pool(2)?];
    let gru = GruPredictor::shipped();
    let portable =
        gru.clone().with_kernel_path(predictor::KernelPath::Portable).expect("the portable path runs anywhere");
    let history: Vec<[f64; 2]> = (0..30).map(|i| [36.0 - 1.8 * (29 - i) as f64, 2.625]).collect();
    let batch: Vec<&[[f64; 2]]> = vec![history.as_slice(); 64];
    let lanes = LaneLayout::default();
    let mut gru_times = [Vec::with_capacity(reps), Vec::with_capacity(reps)];
    let mut batch_times: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(reps / 16));
    for i in 0..reps {
        for (model, times) in [&gru, &portable].into_iter().zip(&mut gru_times) {
            let t = Instant::now();
            model.predict_batch(&[&history], Some(&lanes))?;
            times.push(microseconds(t.elapsed()));
        }
        if i % 16 == 0 {
            let runs =
                [(&gru, &gru_pools[0]), (&portable, &gru_pools[0]), (&gru, &gru_pools[1]), (&gru, &gru_pools[2])];
            for ((model, pool), times) in runs.into_iter().zip(&mut batch_times) {
                // Every batch after the same idle gap, so that no pool finds the other CPU still awake
                // from the run before it.
                std::thread::sleep(BATCH_PAUSE);
                let t = Instant::now();
                pool.install(|| model.predict_batch(&batch, Some(&lanes)))?;
                times.push(microseconds(t.elapsed()) / 64.0);
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();

    let [(calls, ev_paper, tv_paper, sim), (clarabel_calls, ev_paper_clarabel, tv_paper_clarabel, sim_clarabel)] =
        <[_; 2]>::try_from(timings).expect("two backends");
    let (ev, tv, ev_clarabel, tv_clarabel) = (&calls.ev_us, &calls.tv_us, &clarabel_calls.ev_us, &clarabel_calls.tv_us);
    let sim_step_us = median(&sim);
    let result = BenchResult {
        closed_loop_episodes: episodes,
        closed_loop_first_seed: args.seed,
        mpc_ev_paper_us: median(&ev_paper),
        mpc_ev_paper_us_clarabel: median(&ev_paper_clarabel),
        mpc_tv_paper_us: median(&tv_paper),
        mpc_tv_paper_us_clarabel: median(&tv_paper_clarabel),
        mpc_ev_us: median(ev),
        mpc_ev_p99_us: percentile(ev, 0.99),
        mpc_tv_us: median(tv),
        mpc_tv_p99_us: percentile(tv, 0.99),
        mpc_ev_us_clarabel: median(ev_clarabel),
        mpc_ev_p99_us_clarabel: percentile(ev_clarabel, 0.99),
        mpc_tv_us_clarabel: median(tv_clarabel),
        mpc_tv_p99_us_clarabel: percentile(tv_clarabel, 0.99),
        mpc_ev_iterations_mean: mean(calls.ev_iterations.iter().copied()),
        mpc_ev_iterations_mean_cold: mean(cold_calls.ev_iterations.iter().copied()),
        mpc_ev_interior_point_percent: 100.0 * mean(calls.ev_interior_point.iter().copied()),
        mpc_tv_interior_point_percent: 100.0 * mean(calls.tv_interior_point.iter().copied()),
        sim_step_us,
        sim_steps_per_s: 1e6 / sim_step_us,
        sim_step_us_clarabel: median(&sim_clarabel),
        game_step_us: median(&game_steps),
        game_step_p99_us: percentile(&game_steps, 0.99),
        batch64_step_us_per_env_1_thread: batch_times_per_env.one_thread,
        batch64_step_us_per_env_2_threads: batch_times_per_env.two_threads,
        batch64_speedup_2_over_1: batch_times_per_env.one_thread / batch_times_per_env.two_threads,
        batch64_step_us_per_env_2_pinned_threads: batch_times_per_env.two_pinned_threads,
        batch64_speedup_2_pinned_over_1: batch_times_per_env.one_thread / batch_times_per_env.two_pinned_threads,
        batch_pause_ms: BATCH_PAUSE.as_secs_f64() * 1e3,
        batch64_paused_step_us_per_env_1_thread: batch_times_per_env.paused[0],
        batch64_paused_step_us_per_env_2_threads: batch_times_per_env.paused[1],
        batch64_paused_step_us_per_env_2_pinned_threads: batch_times_per_env.paused[2],
        batch64_paused_speedup_2_over_1: batch_times_per_env.paused[0] / batch_times_per_env.paused[1],
        batch64_paused_speedup_2_pinned_over_1: batch_times_per_env.paused[0] / batch_times_per_env.paused[2],
        batch64_step_us_per_env_two_independent_halves: batch_times_per_env.two_independent_halves,
        batch64_speedup_two_independent_halves_over_1: batch_times_per_env.one_thread
            / batch_times_per_env.two_independent_halves,
        gru_kernels: gru.kernel_path().as_str(),
        gru_us: median(&gru_times[0]),
        gru_batch64_us_per_sample: median(&batch_times[0]),
        gru_batch64_2_threads_us_per_sample: median(&batch_times[2]),
        gru_batch64_speedup_2_over_1: median(&batch_times[0]) / median(&batch_times[2]),
        gru_batch64_2_pinned_threads_us_per_sample: median(&batch_times[3]),
        gru_batch64_speedup_2_pinned_over_1: median(&batch_times[0]) / median(&batch_times[3]),
        gru_portable_us: median(&gru_times[1]),
        gru_portable_batch64_us_per_sample: median(&batch_times[1]),
        repetitions: reps,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        let r = &result;
        println!(
            "medians (99th percentiles) over {reps} repetitions; closed loop = the calls of {} episodes",
            r.closed_loop_episodes
        );
        println!(
            "(seeds {}.., repetitions / 50 of them) of the GRU-MPC EV against the TV-MPC:",
            r.closed_loop_first_seed
        );
        println!("                               condensed (p99)        clarabel (p99)      ratio");
        println!(
            "  EV MPC call, closed loop    {:7.1} ({:6.1}) us   {:7.1} ({:6.1}) us   {:5.1}x",
            r.mpc_ev_us,
            r.mpc_ev_p99_us,
            r.mpc_ev_us_clarabel,
            r.mpc_ev_p99_us_clarabel,
            r.mpc_ev_us_clarabel / r.mpc_ev_us
        );
        println!(
            "  TV MPC call, closed loop    {:7.1} ({:6.1}) us   {:7.1} ({:6.1}) us   {:5.1}x",
            r.mpc_tv_us,
            r.mpc_tv_p99_us,
            r.mpc_tv_us_clarabel,
            r.mpc_tv_p99_us_clarabel,
            r.mpc_tv_us_clarabel / r.mpc_tv_us
        );
        println!(
            "  EV MPC call, paper cycle    {:7.1} us            {:7.1} us            {:5.1}x",
            r.mpc_ev_paper_us,
            r.mpc_ev_paper_us_clarabel,
            r.mpc_ev_paper_us_clarabel / r.mpc_ev_paper_us
        );
        println!(
            "  TV MPC call, paper cycle    {:7.1} us            {:7.1} us            {:5.1}x",
            r.mpc_tv_paper_us,
            r.mpc_tv_paper_us_clarabel,
            r.mpc_tv_paper_us_clarabel / r.mpc_tv_paper_us
        );
        println!("  EV solver iterations per closed-loop call (dual active-set + interior-point iterations):");
        println!(
            "                              {:7.2} warm-started, {:.2} cold",
            r.mpc_ev_iterations_mean, r.mpc_ev_iterations_mean_cold
        );
        println!(
            "  calls reaching the interior point: EV {:.2} %, TV {:.2} %",
            r.mpc_ev_interior_point_percent, r.mpc_tv_interior_point_percent
        );
        println!(
            "  simulation step (TV-MPC)    {:7.1} us ({:.0} steps/s), clarabel {:.1} us",
            r.sim_step_us, r.sim_steps_per_s, r.sim_step_us_clarabel
        );
        println!(
            "  game step (both game_mpc)   {:7.1} us (p99 {:.1}), the closed-loop episodes",
            r.game_step_us, r.game_step_p99_us
        );
        println!(
            "  64-env batch step, per env  {:7.1} us on 1 thread, {:.1} us on 2 ({:.2}x), {:.1} us on 2 pinned ({:.2}x); two independent halves {:.1} us ({:.2}x)",
            r.batch64_step_us_per_env_1_thread,
            r.batch64_step_us_per_env_2_threads,
            r.batch64_speedup_2_over_1,
            r.batch64_step_us_per_env_2_pinned_threads,
            r.batch64_speedup_2_pinned_over_1,
            r.batch64_step_us_per_env_two_independent_halves,
            r.batch64_speedup_two_independent_halves_over_1
        );
        println!(
            "    with a {} ms pause per step {:7.1} us on 1 thread, {:.1} us on 2 ({:.2}x), {:.1} us on 2 pinned ({:.2}x)",
            BATCH_PAUSE.as_millis(),
            r.batch64_paused_step_us_per_env_1_thread,
            r.batch64_paused_step_us_per_env_2_threads,
            r.batch64_paused_speedup_2_over_1,
            r.batch64_paused_step_us_per_env_2_pinned_threads,
            r.batch64_paused_speedup_2_pinned_over_1
        );
        println!(
            "  GRU prediction              {:7.1} us ({} kernels), portable {:.1} us",
            r.gru_us, r.gru_kernels, r.gru_portable_us
        );
        println!(
            "  GRU prediction, batch of 64 {:7.1} us per prediction, portable {:.1} us; after a {} ms pause on 2 threads {:.1} us ({:.2}x), on 2 pinned {:.1} us ({:.2}x)",
            r.gru_batch64_us_per_sample,
            r.gru_portable_batch64_us_per_sample,
            BATCH_PAUSE.as_millis(),
            r.gru_batch64_2_threads_us_per_sample,
            r.gru_batch64_speedup_2_over_1,
            r.gru_batch64_2_pinned_threads_us_per_sample,
            r.gru_batch64_speedup_2_pinned_over_1
        );
    }
    Ok(())
}
