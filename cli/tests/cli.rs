//! The `lanechange` binary end to end.

use assert_cmd::Command;
use serde_json::Value;

fn lanechange() -> Command {
    Command::cargo_bin("lanechange").unwrap()
}

#[test]
fn every_subcommand_has_help() {
    for sub in ["paper", "mpc", "evaluate", "bench", "dataset", "predict"] {
        let out = lanechange().args([sub, "--help"]).output().unwrap();
        assert!(out.status.success(), "{sub} --help failed");
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"), "{sub}");
    }
    assert!(lanechange().arg("--help").output().unwrap().status.success());
}

/// `n` as the help texts spell it: `100000` -> `100,000`.
fn with_thousands_separators(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// The bounds the help texts state are the ones the parsers enforce: the bound passes the parser (a run
/// that then fails on something else, before any work) and one more is refused naming the flag.
#[test]
fn help_texts_state_the_bounds_the_parsers_enforce() {
    let steps = env::agent::MAX_EPISODE_STEPS as u64;
    for (sub, flag, bound) in [
        ("evaluate", "--episodes", lanechange_cli::commands::MAX_EPISODES),
        ("evaluate", "--steps", steps),
        ("paper", "--steps", steps),
    ] {
        let help = String::from_utf8_lossy(&lanechange().args([sub, "--help"]).output().unwrap().stdout).into_owned();
        let text = help.split(flag).nth(1).unwrap_or_default().split("\n  -").next().unwrap_or_default().to_owned();
        assert!(text.contains(&format!("at most {}", with_thousands_separators(bound))), "{sub} {flag}: {text}");
        let beyond =
            lanechange().args([sub, flag, &(bound + 1).to_string(), "--config", "/nonexistent.json"]).output().unwrap();
        assert!(String::from_utf8_lossy(&beyond.stderr).contains(flag), "{sub} {flag} {}", bound + 1);
        let at = lanechange().args([sub, flag, &bound.to_string(), "--config", "/nonexistent.json"]).output().unwrap();
        assert!(String::from_utf8_lossy(&at.stderr).contains("cannot read /nonexistent.json"), "{sub} {flag} {bound}");
    }
    assert_eq!(with_thousands_separators(1_234_567), "1,234,567");
}

#[test]
fn paper_writes_json_and_png_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let run = |sub: &str| {
        let out_dir = dir.path().join(sub);
        let out = lanechange().args(["paper", "--out"]).arg(&out_dir).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stdout).contains("collision:              false"));
        let png = std::fs::read(out_dir.join("paper_scenario.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        std::fs::read_to_string(out_dir.join("paper_scenario.json")).unwrap()
    };
    let a = run("a");
    assert_eq!(a, run("b"), "same scenario, same JSON");
    let json: Value = serde_json::from_str(&a).unwrap();
    assert_eq!(json["dt"], 0.2);
    assert_eq!(json["ev_states"].as_array().unwrap().len(), 12);
    assert_eq!(json["tv_states"][0], serde_json::json!([36.0, 2.625, 0.0, 18.0]));
    assert_eq!(json["ev_inputs"].as_array().unwrap().len(), 11);
    assert_eq!(json["tv_predictions"].as_array().unwrap().len(), 11);
    assert_eq!(json["tv_predictions"][0].as_array().unwrap().len(), 10);
    assert_eq!(json["collision"], false);
    assert_eq!(json["ev_driver"], "gru_mpc", "the GRU is the default predictor");
    assert!(json["min_distance_m"].as_f64().unwrap() > 0.0);
}

#[test]
fn paper_steps_option_changes_the_length() {
    let dir = tempfile::tempdir().unwrap();
    let out = lanechange()
        .args(["paper", "--steps", "3", "--predictor", "oracle", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("paper_scenario.json")).unwrap()).unwrap();
    assert_eq!(json["ev_states"].as_array().unwrap().len(), 4);
    assert_eq!(json["ev_driver"], "oracle_mpc");
}

fn solve(problem: &str) -> std::process::Output {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("problem.json");
    std::fs::write(&path, problem).unwrap();
    lanechange().args(["mpc", "--problem"]).arg(&path).output().unwrap()
}

#[test]
fn mpc_solves_a_problem_with_safety_constraint() {
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [36.0 + 3.6 * k as f64, (2.625 + 0.8 * k as f64).min(7.875)]).collect();
    let problem =
        serde_json::json!({"state": [28.0, 7.875, 0.0, 20.0], "y_ref": 7.875, "v_ref": 20.0, "tv_positions": tv});
    let out = solve(&problem.to_string());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["inputs"].as_array().unwrap().len(), 10);
    assert_eq!(json["states"].as_array().unwrap().len(), 11);
    assert_eq!(json["slacks"].as_array().unwrap().len(), 10);
    assert_eq!(json["status"], "solved");
    assert!(json["iterations"].as_u64().unwrap() > 0);
    assert!(json["solve_time_us"].as_f64().unwrap() > 0.0);
    assert!(json["inputs"][0][0].as_f64().unwrap() < -1.0, "EV brakes");
    assert_eq!(json["backend"], "condensed");
    assert_eq!(json["clarabel_stand_ins"], 0);
    // The same problem with clarabel selected through the problem's config, to its tolerance.
    let mut with_clarabel = problem.clone();
    with_clarabel["config"] = serde_json::json!({"solver": {"backend": "clarabel"}});
    let reference: Value = serde_json::from_slice(&solve(&with_clarabel.to_string()).stdout).unwrap();
    assert_eq!(reference["backend"], "clarabel");
    let first = |j: &Value| j["inputs"][0][0].as_f64().unwrap();
    assert!((first(&json) - first(&reference)).abs() < 1e-4, "{} vs {}", first(&json), first(&reference));
}

#[test]
fn mpc_accepts_config_overrides_and_linearization_points() {
    let points: Vec<[f64; 2]> = (1..=5).map(|k| [28.0 + 4.0 * k as f64, 7.875]).collect();
    let tv: Vec<[f64; 2]> = (1..=5).map(|k| [40.0 + 3.0 * k as f64, 7.875]).collect();
    let problem = serde_json::json!({"state": [28.0, 7.875, 0.0, 20.0], "y_ref": 7.875, "v_ref": 20.0,
        "tv_positions": tv, "linearization_points": points, "config": {"horizon": 5}});
    let out = solve(&problem.to_string());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["inputs"].as_array().unwrap().len(), 5);
    assert_eq!(json["linearization_points"], serde_json::json!(points));
    // A preset name stands for its fields, as in a SimConfig.
    let plain = serde_json::json!({"state": [28.0, 7.875, 0.05, 20.0], "y_ref": 5.0, "v_ref": 22.0});
    let (mut by_name, mut by_fields) = (plain.clone(), plain.clone());
    by_name["config"] = serde_json::json!("defensive");
    by_fields["config"] = serde_json::to_value(controller::MpcConfig::defensive()).unwrap();
    let inputs = |p: &Value| -> Value {
        let out = solve(&p.to_string());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<Value>(&out.stdout).unwrap()["inputs"].clone()
    };
    assert_eq!(inputs(&by_name), inputs(&by_fields));
    assert_ne!(inputs(&by_name), inputs(&plain), "the preset is not the default config");
}

#[test]
fn mpc_bad_input_fails_with_a_message_naming_the_problem() {
    let cases = [
        (r#"{"state": [0, 1, 2], "y_ref": 1, "v_ref": 1}"#, "state"),
        (r#"{"state": [0, 1, 0, 2], "v_ref": 1}"#, "y_ref"),
        (r#"{"state": [0, 1, 0, 2], "y_ref": 1, "v_ref": 1, "speed": 3}"#, "speed"),
        (r#"{"state": [0, 1, 0, 2], "y_ref": 1, "v_ref": 1, "tv_positions": [[0, 0]]}"#, "tv_positions"),
        (
            r#"{"state": [0, 1, 0, 2], "y_ref": 1, "v_ref": 1, "tv_positions": [[0, 0], [1, 2, 3]]}"#,
            "at `tv_positions`: point 1 has 3 coordinates, expected [x, y]",
        ),
        (r#"{"state": [0, 1, 0, 2], "y_ref": 1, "v_ref": 1, "config": {"horizon": 0}}"#, "horizon"),
        (r#"{"state": [0, 1, 0, 2], "y_ref": 1, "v_ref": 1, "linearization_points": []}"#, "linearization_points"),
        ("not json", "invalid JSON"),
        (r#"{"state": [0, 1, 0, 2], "y_ref": 1, "v_ref": 1} {"state": [9, 9, 9, 9]}"#, "text after its object"),
        // In a JSON author's words, not Rust's ("expected usize").
        (
            r#"{"state": [0, 1, 0, 2], "y_ref": 1, "v_ref": 1, "config": {"horizon": -1}}"#,
            "at `config.horizon`: invalid value: integer `-1`, expected a non-negative integer at line 1",
        ),
    ];
    for (problem, needle) in cases {
        let out = solve(problem);
        assert_eq!(out.status.code(), Some(2), "{problem}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{problem}: {err}");
    }
    let out = lanechange().args(["mpc", "--problem", "/nonexistent.json"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn bench_json_reports_the_documented_keys() {
    let out = lanechange().args(["bench", "--json", "--repetitions", "20", "--seed", "10000"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    let keys = [
        "mpc_ev_us",
        "mpc_tv_us",
        "mpc_ev_us_clarabel",
        "mpc_tv_us_clarabel",
        "mpc_ev_p99_us",
        "mpc_tv_p99_us",
        "mpc_ev_p99_us_clarabel",
        "mpc_tv_p99_us_clarabel",
        "sim_step_us",
        "sim_steps_per_s",
        "sim_step_us_clarabel",
        "game_step_us",
        "game_step_p99_us",
        "gru_us",
        "gru_batch64_us_per_sample",
    ];
    for key in keys {
        let value = json[key].as_f64().unwrap_or_else(|| panic!("{key} missing"));
        // Microseconds of real work: a call cannot take less than 0.1 us or more than a second.
        assert!(key == "sim_steps_per_s" || (0.1..1e6).contains(&value), "{key} = {value}");
    }
    assert!(json["game_step_p99_us"].as_f64() >= json["game_step_us"].as_f64());
    for backend in ["", "_clarabel"] {
        let (median, p99) = (
            json[format!("mpc_ev_us{backend}")].as_f64().unwrap(),
            json[format!("mpc_ev_p99_us{backend}")].as_f64().unwrap(),
        );
        assert!(p99 >= median, "p99 {p99} below median {median}");
    }
    assert!((json["sim_steps_per_s"].as_f64().unwrap() * json["sim_step_us"].as_f64().unwrap() - 1e6).abs() < 1.0);
    assert_eq!(json["closed_loop_first_seed"], 10000);
    // Every MPC call runs at least one iteration (of the dual active-set method or the interior point).
    for key in ["mpc_ev_iterations_mean", "mpc_ev_iterations_mean_cold"] {
        let mean = json[key].as_f64().unwrap_or_else(|| panic!("{key} missing"));
        assert!((1.0..100.0).contains(&mean), "{key} = {mean}");
    }
}

#[test]
fn evaluate_reports_rates_over_seeded_episodes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("evaluation");
    let out = lanechange()
        .args(["evaluate", "--episodes", "4", "--steps", "10", "--drivers", "cv_mpc,mpc", "--json", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = json.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!((rows[0]["driver"].as_str(), rows[1]["driver"].as_str()), (Some("cv_mpc"), Some("mpc")));
    assert_eq!(rows[0]["episodes"], 5, "4 seeded + the paper scenario");
    // Each rate is the share of the episodes (written next to the table) that have the event.
    let episodes: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("episodes.json")).unwrap()).unwrap();
    for (row, (driver, metrics)) in
        rows.iter().zip(episodes.as_array().unwrap().iter().map(|d| (&d[0], d[1].as_array().unwrap())))
    {
        assert_eq!(&row["driver"], driver);
        for (rate, flag) in [("collision_rate", "collision"), ("off_road_rate", "off_road")] {
            let count = metrics.iter().filter(|m| m[flag].as_bool().unwrap()).count();
            assert_eq!(row[rate].as_f64().unwrap(), count as f64 / metrics.len() as f64, "{driver} {rate}");
        }
    }
    assert!(rows[1]["prediction_rmse_1s_m"].is_null(), "no predictor, no prediction error");
    let bad = lanechange().args(["evaluate", "--drivers", "nonsense"]).output().unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("cv_mpc"));
}

#[test]
fn configs_name_mpc_presets_and_bad_fields_inside_them_by_path() {
    let dir = tempfile::tempdir().unwrap();
    let run = |config: &str| {
        let path = dir.path().join("sim.json");
        std::fs::write(&path, config).unwrap();
        lanechange()
            .args(["evaluate", "--episodes", "1", "--steps", "2", "--drivers", "cv_mpc", "--config"])
            .arg(&path)
            .output()
            .unwrap()
    };
    assert!(run(r#"{"ev_mpc": "defensive", "tv_mpc": "comfort"}"#).status.success());
    for (config, named) in [
        (r#"{"ev_mpc": {"weights": {"input": [1, "x"]}}}"#, "ev_mpc.weights.input[1]"),
        (r#"{"tv_mpc": {"horizn": 3}}"#, "tv_mpc.horizn"),
        (r#"{"tv_mpc": "reckless"}"#, "defensive"),
    ] {
        let out = run(config);
        assert!(!out.status.success(), "{config} accepted");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(named), "{config}: {stderr}");
    }
}

#[test]
fn dataset_summary_has_the_papers_counts() {
    let out = lanechange().args(["dataset", "--paper", "--summary"]).output().unwrap();
    assert!(out.status.success());
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (&json["samples"], &json["train"], &json["test"]),
        (&Value::from(6622), &Value::from(3973), &Value::from(2649))
    );
    assert_eq!(json["train_digest"].as_str().unwrap().len(), 64, "a SHA-256 in hex");
    assert_eq!(
        json["matches_shipped_model"],
        Value::Bool(false),
        "the shipped model was trained on the closed-loop set"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("paper.json");
    assert!(lanechange().args(["dataset", "--paper", "--out"]).arg(&path).output().unwrap().status.success());
    let written: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(written["train"]["histories"].as_array().unwrap().len(), 3973 * 60);
}

/// The shipped model's training data regenerate to the bytes it was trained on (the digest in its
/// metadata), so `lanechange train-predictor --data closed-loop --lane-offset-input ...` (README)
/// reproduces its inputs at this commit.
#[test]
fn the_shipped_models_training_data_regenerate_to_the_same_digest() {
    let out = lanechange().args(["dataset", "--data", "closed-loop", "--summary"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["matches_shipped_model"], Value::Bool(true), "{json}");
    let shipped = predictor::GruPredictor::shipped_weights().training_data.expect("the shipped model records its data");
    assert_eq!(json["train_digest"].as_str(), Some(shipped.train_digest.as_str()));
    assert_eq!(json["train"].as_u64(), Some(shipped.train_samples as u64));
}

#[test]
fn predict_continues_a_history_in_the_absolute_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("history.json");
    let history: Vec<[f64; 2]> = (0..30).map(|i| [500.0 + 2.0 * i as f64, 7.875]).collect();
    std::fs::write(&path, serde_json::json!({ "history": history }).to_string()).unwrap();
    let out = lanechange().args(["predict", "--history"]).arg(&path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    let future = json["future"].as_array().unwrap();
    assert_eq!(future.len(), 30);
    let last = future[29].as_array().unwrap();
    assert!((last[0].as_f64().unwrap() - (558.0 + 60.0)).abs() < 1.0, "{last:?}");
    assert!((last[1].as_f64().unwrap() - 7.875).abs() < 0.3, "{last:?}");

    std::fs::write(&path, r#"{"history": [[0, 0], [1, 0]]}"#).unwrap();
    let out = lanechange().args(["predict", "--history"]).arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("30 points"));
    let bad_model = dir.path().join("bad.safetensors");
    std::fs::write(&bad_model, b"garbage").unwrap();
    std::fs::write(&path, serde_json::json!({ "history": history }).to_string()).unwrap();
    let out = lanechange().args(["predict", "--history"]).arg(&path).arg("--model").arg(&bad_model).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("corrupt"));
}

#[test]
fn dataset_out_npz_writes_numpy_arrays_by_extension() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("paper.npz");
    Command::cargo_bin("lanechange").unwrap().args(["dataset", "--paper", "--out"]).arg(&path).assert().success();
    let file = std::fs::File::open(&path).unwrap();
    let mut archive = zip::ZipArchive::new(file).unwrap();
    let mut names: Vec<String> = archive.file_names().map(str::to_owned).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "calibration.npy",
            "dt_s.npy",
            "lane_count.npy",
            "lane_width_m.npy",
            "test_futures.npy",
            "test_histories.npy",
            "test_lane_centers.npy",
            "train_futures.npy",
            "train_histories.npy",
            "train_lane_centers.npy"
        ]
    );
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut archive.by_name("train_histories.npy").unwrap(), &mut bytes).unwrap();
    let header = String::from_utf8_lossy(&bytes[10..138]);
    assert!(header.contains("'shape': (3973, 30, 2)"), "{header}");
    assert_eq!(bytes.len(), 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize + 3973 * 30 * 2 * 4);
    // A count is an integer, as numpy would store it.
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut archive.by_name("lane_count.npy").unwrap(), &mut bytes).unwrap();
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert!(String::from_utf8_lossy(&bytes[10..10 + header_len]).contains("'descr': '<i8'"));
    assert_eq!(i64::from_le_bytes(bytes[10 + header_len..].try_into().unwrap()), 3);
}

#[test]
fn interaction_tables_every_pair_with_one_row_per_hedge_of_a_predicting_ev() {
    let dir = tempfile::tempdir().unwrap();
    let out = lanechange()
        .args(["interaction", "--episodes", "2", "--ev-drivers", "gru_mpc,mpc", "--hedges", "none,both"])
        .args(["--tv-drivers", "reactive_mpc,game_mpc", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.lines().all(|l| l.chars().count() <= 120), "{stdout}");
    let rows: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summaries.json")).unwrap()).unwrap();
    let keys: Vec<(String, String, String)> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["ev_driver"].to_string(), r["hedge"].to_string(), r["tv_driver"].to_string()))
        .collect();
    let expected: Vec<(String, String, String)> = ["reactive_mpc", "game_mpc"]
        .iter()
        .flat_map(|tv| [("gru_mpc", "none", tv), ("gru_mpc", "both", tv), ("mpc", "-", tv)])
        .map(|(e, h, t)| (format!("\"{e}\""), format!("\"{h}\""), format!("\"{t}\"")))
        .collect();
    assert_eq!(keys, expected);
    // Three episodes each (two seeds and the paper scenario); the game TV reports its convergence.
    assert!(rows.as_array().unwrap().iter().all(|r| r["summary"]["episodes"] == 3));
    assert!(rows[3]["summary"]["game_converged_rate"].as_f64().is_some());
    assert!(std::fs::read_to_string(dir.path().join("results.md")).unwrap().lines().count() == 8);
    // Every summary has the columns of `lanechange evaluate --json`, the per-phase RMSEs included: the
    // GRU-MPC's steady-phase error is a number, the MPC without predictor has none.
    for row in rows.as_array().unwrap() {
        let steady = &row["summary"]["prediction_rmse_steady_1s_m"];
        assert_eq!(steady.is_f64(), row["ev_driver"] == "gru_mpc", "{row}");
    }
}

/// A `reactive_mpc` EV plans with `reactive.mpc`: the hedges do not change it, so it gets one row, and the
/// command says why.
#[test]
fn interaction_gives_an_ev_the_hedges_do_not_change_one_row() {
    let dir = tempfile::tempdir().unwrap();
    let out = lanechange()
        .args(["interaction", "--episodes", "1", "--ev-drivers", "reactive_mpc", "--tv-drivers", "mpc", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("reactive_mpc plans with its own MPC config"));
    let rows: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summaries.json")).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 1);
    assert_eq!(rows[0]["hedge"], "-");
}

/// Counts past their bounds, seeds that would wrap, repeated or agent-only drivers and an output folder
/// that cannot be made are refused with exit code 2 before any episode runs.
#[test]
fn bad_counts_seeds_driver_lists_and_output_folders_are_refused_before_any_work() {
    let file = tempfile::NamedTempFile::new().unwrap();
    let not_a_folder = file.path().join("out");
    let not_a_folder = not_a_folder.to_str().unwrap();
    for (args, message) in [
        (vec!["evaluate", "--episodes", "18446744073709551615"], "--episodes"),
        (vec!["evaluate", "--steps", "4294967296", "--episodes", "1"], "--steps"),
        (vec!["paper", "--steps", "0"], "--steps"),
        (vec!["bench", "--repetitions", "5"], "--repetitions"),
        (vec!["bench", "--repetitions", "50", "--seed", "18446744073709551615"], "--seed"),
        (vec!["evaluate", "--episodes", "3", "--seed", "18446744073709551615"], "--seed"),
        (vec!["evaluate", "--drivers", "cv_mpc,cv_mpc", "--episodes", "1"], "listed twice"),
        (vec!["evaluate", "--drivers", "external", "--episodes", "1"], "`external`"),
        (vec!["interaction", "--hedges", "none,none", "--episodes", "1"], "listed twice"),
        (vec!["evaluate", "--tv", "oracle_mpc", "--episodes", "1"], "--drivers oracle_mpc with --tv oracle_mpc"),
        (
            vec!["interaction", "--ev-drivers", "cv_mpc,oracle_mpc", "--tv-drivers", "oracle_mpc", "--episodes", "1"],
            "--ev-drivers oracle_mpc with --tv-drivers oracle_mpc",
        ),
        (vec!["evaluate", "--drivers", "mpc", "--episodes", "1", "--no-paper", "--out", not_a_folder], "cannot create"),
    ] {
        let out = lanechange().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(message) && !stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?} ran before refusing: {}", String::from_utf8_lossy(&out.stdout));
    }
}

#[test]
fn the_last_u64_is_a_seed_like_any_other() {
    let args = ["evaluate", "--drivers", "mpc", "--episodes", "1", "--no-paper", "--seed", "18446744073709551615"];
    let out = lanechange().args(args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_json_input_is_one_object_of_bounded_size() {
    let array = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(array.path(), "[0.4]").unwrap();
    let array = array.path().to_str().unwrap();
    for (args, message) in [
        // serde would read `[0.4]` as the first field, `control_period_s`.
        (vec!["paper", "--config", array], "expected an object"),
        (vec!["mpc", "--problem", "/dev/zero"], "larger than 64 MiB"),
    ] {
        let out = lanechange().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
}
