//! Evaluation metrics on a hand-made trajectory, against values computed by hand.

use env::evaluation::{
    summaries_csv, summaries_markdown, summary_columns, DriverSummary, EpisodeMetrics, PredictionPhase,
};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use env::{ControlInput, Footprint, Road, Scenario, Trajectory, VehicleState};

fn hand_made() -> Trajectory {
    let speeds = [20.0, 19.0, 18.0, 19.0, 20.0, 20.0];
    let ev_states: Vec<VehicleState> =
        speeds.iter().enumerate().map(|(k, &v)| VehicleState::new(4.0 * k as f64, 7.875, 0.0, v)).collect();
    let tv_states: Vec<VehicleState> =
        (0..6).map(|k| VehicleState::new(10.0 + 4.0 * k as f64, 7.875, 0.0, 20.0)).collect();
    let accel = [-5.0, -5.0, 5.0, 5.0, 0.0];
    let steer = [0.0, 0.1, 0.1, 0.0, 0.0];
    let ev_inputs: Vec<ControlInput> = accel.iter().zip(steer).map(|(&a, d)| ControlInput::new(a, d)).collect();
    // The first prediction is 0.3 m / 0.4 m off at 1 s (step 5); the others have no truth left.
    let mut first: Vec<[f64; 2]> = (1..=10).map(|j| [10.0 + 4.0 * j as f64, 7.875]).collect();
    first[4] = [30.0 + 0.3, 7.875 + 0.4];
    let tv_predictions = std::iter::once(first).chain((1..5).map(|_| vec![[0.0, 0.0]; 10])).collect();
    Trajectory {
        dt: 0.2,
        road: Road::default(),
        footprint: Footprint::default(),
        scenario: Scenario::paper(),
        ev_driver: "hand".into(),
        tv_driver: "hand".into(),
        ev_states,
        tv_states,
        ev_inputs,
        tv_inputs: vec![ControlInput::ZERO; 5],
        tv_predictions,
        ev_mpc: vec![None; 5],
        tv_mpc: vec![None; 5],
        ellipse_values: vec![2.0, 1.5, 1.2, 1.4, 1.6, 1.8],
        distances_m: vec![5.0, 4.0, 3.0, 3.5, 4.0, 4.5],
        collision: false,
        off_road: false,
        min_ellipse_value: 1.2,
        min_distance_m: 3.0,
    }
}

#[test]
fn metrics_of_a_hand_made_trajectory() {
    let m = EpisodeMetrics::from_trajectory(&hand_made());
    assert_eq!(m.steps, 5);
    assert!((m.mean_speed_m_s - 116.0 / 6.0).abs() < 1e-12);
    // Slowest at step 2 (18 m/s); back within 0.5 m/s of 20 at step 4: 0.4 s.
    assert!((m.time_to_recover_s - 0.4).abs() < 1e-12);
    // |da| = 0, 10, 0, 5 over 0.2 s -> 0, 50, 0, 25 m/s^3; |d delta| = 0.1, 0, 0.1, 0 -> 0.5, 0, 0.5, 0 rad/s.
    assert!((m.mean_abs_jerk - 18.75).abs() < 1e-12);
    assert!((m.mean_abs_steering_rate - 0.25).abs() < 1e-12);
    assert!((m.prediction_rmse_1s_m - (0.125f64).sqrt()).abs() < 1e-9);
    assert!(m.prediction_rmse_2s_m.is_nan(), "no truth 2 s after any prediction");
    assert_eq!((m.min_ellipse_value, m.min_distance_m), (1.2, 3.0));
    assert!(m.solve_times_us.is_empty());
    // 20 m in 1 s at a reference of 20 m/s: nothing lost.
    assert!(m.time_lost_s.abs() < 1e-12);
    // The paper's TV plans its cut-in at once, 10 m ahead at the EV's speed (acceptable: 10 >= 5 + 2);
    // its centre is in the EV's lane throughout.
    assert!(m.tv_cut_in_acceptable && m.tv_cut_in_completed);
    assert_eq!((m.game_steps, m.game_converged_steps, m.game_rounds), (0, 0, 0));
}

#[test]
fn summaries_aggregate_and_format_every_column() {
    let a = EpisodeMetrics::from_trajectory(&hand_made());
    let mut b = a.clone();
    b.collision = true;
    b.min_distance_m = 0.0;
    b.time_to_recover_s = f64::NAN;
    b.solve_times_us = vec![100.0, 300.0];
    b.clarabel_stand_ins = 1;
    b.mpc_fallbacks = 2;
    let s = DriverSummary::from_episodes("hand", &[a, b]);
    assert_eq!((s.collision_rate, s.worst_min_distance_m, s.mean_min_distance_m), (0.5, 0.0, 1.5));
    assert_eq!((s.not_recovered_rate, s.mean_time_to_recover_s), (0.5, 0.4));
    assert_eq!((s.mean_solve_time_us, s.p99_solve_time_us), (200.0, 300.0));
    // Per EV MPC call: 1 stand-in and 2 fallbacks over the 2 timed calls.
    assert_eq!((s.clarabel_stand_in_rate, s.mpc_fallback_rate), (0.5, 1.0));
    let csv = summaries_csv(std::slice::from_ref(&s));
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, summary_columns());
    assert_eq!((header.len(), header[0], header[2]), (33, "driver", "collision_rate"));
    assert_eq!(
        &header[24..27],
        [
            "prediction_rmse_before_onset_0.5s_m",
            "prediction_rmse_before_onset_1s_m",
            "prediction_rmse_before_onset_2s_m"
        ]
    );
    assert_eq!(header[32], "prediction_rmse_steady_2s_m");
    assert_eq!(lines.next().unwrap().split(',').count(), header.len());
    let md = summaries_markdown(&[s]);
    assert_eq!(md.lines().count(), 3);
    assert!(md.contains("| hand | 2 | 0.5000 |"));
    // NaN survives a JSON round trip as null.
    let json = serde_json::to_string(&EpisodeMetrics::from_trajectory(&hand_made())).unwrap();
    assert!(json.contains("\"prediction_rmse_2s_m\":null"));
    let back: EpisodeMetrics = serde_json::from_str(&json).unwrap();
    assert!(back.prediction_rmse_2s_m.is_nan());
}

/// A TV on a curved path (x = k^2 + 10 k) changing lanes at 0.3 s (the first control step at or after it:
/// 0.4 s), 14 control periods of 0.2 s; the EV predicts it off by a constant offset that depends on the
/// phase of the prediction: (0, 1) m before the onset, (2, 0) m in its first second, (0, 3) m after.
fn phased() -> Trajectory {
    let mut t = hand_made();
    let n = 15;
    let position = |k: usize| [(k * k + 10 * k) as f64, 2.625];
    t.tv_states = (0..n).map(|k| VehicleState::new(position(k)[0], position(k)[1], 0.0, 20.0)).collect();
    t.ev_states = vec![t.ev_states[0]; n];
    t.scenario.tv_task.lane_change_start_s = 0.3;
    t.tv_predictions = (0..n - 1)
        .map(|k| {
            let offset = match k {
                0..=2 => [0.0, 1.0],
                3..=7 => [2.0, 0.0],
                _ => [0.0, 3.0],
            };
            (1..=10)
                .map(|j| {
                    let p = position(k + j);
                    [p[0] + offset[0], p[1] + offset[1]]
                })
                .collect()
        })
        .collect();
    t.ev_inputs = vec![ControlInput::ZERO; n - 1];
    t.ev_mpc = vec![None; n - 1];
    t
}

#[test]
fn prediction_errors_are_split_by_the_phase_of_the_manoeuvre() {
    assert_eq!(
        PredictionPhase::at(0.4, Some(0.4)),
        PredictionPhase::BeforeOnset,
        "at the switch nothing has moved yet"
    );
    assert_eq!(PredictionPhase::at(0.6, Some(0.4)), PredictionPhase::FirstSecondAfterOnset);
    assert_eq!(PredictionPhase::at(1.4, Some(0.4)), PredictionPhase::FirstSecondAfterOnset);
    assert_eq!(PredictionPhase::at(1.6, Some(0.4)), PredictionPhase::Steady);
    assert_eq!(PredictionPhase::at(0.0, None), PredictionPhase::Steady, "a lane-keeping TV has no onset");

    let m = EpisodeMetrics::from_trajectory(&phased());
    let e = &m.prediction_errors;
    // Element-wise RMSE of a constant offset (a, b): sqrt((a^2 + b^2) / 2), at every horizon, the 0.5 s
    // one (2.5 periods) interpolated between periods for prediction and truth alike.
    let expected = [0.5f64.sqrt(), 2.0f64.sqrt(), 4.5f64.sqrt()];
    for phase in 0..3 {
        for h in (0..3).filter(|&h| (phase, h) != (2, 2)) {
            assert!(
                (e.rmse(phase, h) - expected[phase]).abs() < 1e-12,
                "phase {phase} horizon {h}: {}",
                e.rmse(phase, h)
            );
        }
    }
    // Predictions made at k = 0..=2, 3..=7, 8..=13 with truth 1 s (5 periods) ahead: k + 5 <= 14.
    assert_eq!([e.count[0][1], e.count[1][1], e.count[2][1]], [6, 10, 4]);
    // 0.5 s ahead needs the truth 3 periods on (k + 3 <= 14); 2 s ahead (10 periods) only k <= 4.
    assert_eq!([e.count[0][0], e.count[1][0], e.count[2][0]], [6, 10, 8]);
    assert_eq!([e.count[0][2], e.count[1][2], e.count[2][2]], [6, 4, 0]);
    assert!(e.rmse(2, 2).is_nan());
    // The episode's overall 1 s RMSE pools the phases: (3 * 1 + 5 * 4 + 2 * 9) / 20 squared metres.
    assert!((m.prediction_rmse_1s_m - (41.0f64 / 20.0).sqrt()).abs() < 1e-12);
    // Summaries pool sums, not per-episode RMSEs.
    let s = DriverSummary::from_episodes("phased", &[m.clone(), EpisodeMetrics::from_trajectory(&hand_made())]);
    assert_eq!(
        s.prediction_errors.count[1][0],
        m.prediction_errors.count[1][0] + EpisodeMetrics::from_trajectory(&hand_made()).prediction_errors.count[1][0]
    );
}

#[test]
fn the_terminal_table_keeps_to_120_characters_and_aligns_its_columns() {
    let episodes = [EpisodeMetrics::from_trajectory(&phased())];
    let rows: Vec<DriverSummary> = ["gru_mpc", "oracle_mpc", "sixteen_chars_mp"]
        .iter()
        .map(|d| DriverSummary::from_episodes(d, &episodes))
        .collect();
    let table = env::evaluation::summaries_terminal(&rows);
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 4);
    assert!(lines.iter().all(|l| l.chars().count() <= 120), "{table}");
    assert!(lines[0].starts_with("driver") && lines[3].starts_with("sixteen_chars_mp"));
    // Right-aligned numbers: every row ends where the header does.
    assert!(lines.iter().all(|l| l.len() == lines[0].len()), "{table}");
}

/// Episode metrics without the wall-clock solve times (which differ from run to run).
fn without_timing(metrics: &[env::evaluation::EpisodeMetrics]) -> Vec<serde_json::Value> {
    metrics
        .iter()
        .map(|e| {
            let mut v = serde_json::to_value(e).unwrap();
            v.as_object_mut().unwrap().retain(|k, _| !k.contains("solve_time"));
            v
        })
        .collect()
}

/// The evaluation `evaluation` with the EV driver's requests answered by `predictor`, and how many calls
/// it took.
fn answered_by(
    evaluation: &env::evaluation::Evaluation<'_>,
    predictor: &mut dyn predictor::TrajectoryPredictor,
) -> (Vec<env::evaluation::EpisodeMetrics>, usize) {
    let mut calls = 0;
    let mut answer = |requests: &[predictor::PredictionRequest<'_>]| {
        calls += 1;
        requests.iter().map(|r| predictor.predict(r).map_err(|e| env::EnvError::predictor_failed("ev", &e))).collect()
    };
    let metrics = evaluation.run_in_lockstep(&mut answer).unwrap();
    (metrics, calls)
}

#[test]
fn a_lockstep_evaluation_drives_with_the_answers_it_is_given() {
    let (config, registry) = (env::SimConfig::default(), env::DriverRegistry::new());
    let seeds: Vec<u64> = (0..12).collect();
    let (gru_mpc, cv_mpc, mpc) =
        (env::DriverKind::GruMpc.into(), env::DriverKind::CvMpc.into(), env::DriverKind::Mpc.into());
    let gru_evaluation = env::evaluation::Evaluation {
        config: &config,
        ev: &gru_mpc,
        tv: &mpc,
        registry: &registry,
        seeds: &seeds,
        steps: 50,
        include_paper: true,
    };
    let cv_evaluation = env::evaluation::Evaluation { ev: &cv_mpc, ..gru_evaluation };
    // Answered by the GRU, the GRU-MPC's episodes are the parallel runner's, one call per control period
    // (the paper scenario runs all 50) ...
    let (with_gru, calls) = answered_by(&gru_evaluation, &mut predictor::GruPredictor::shipped());
    assert_eq!(without_timing(&with_gru), without_timing(&gru_evaluation.run(|| {}).unwrap()));
    assert_eq!(calls, 50);
    // ... and answered by constant velocity, they are the CV-MPC's: the answers drive, not the driver's
    // own predictor.
    let (with_cv, _) = answered_by(&gru_evaluation, &mut predictor::ConstantVelocity);
    assert_eq!(without_timing(&with_cv), without_timing(&cv_evaluation.run(|| {}).unwrap()));
    // A wrong number of answers is an error, not a step on stale predictions.
    let mut short = |requests: &[predictor::PredictionRequest<'_>]| Ok(vec![vec![[0.0, 0.0]; 10]; requests.len() - 1]);
    let refused = gru_evaluation.run_in_lockstep(&mut short);
    assert!(matches!(refused, Err(env::EnvError::State(reason)) if reason.contains("answers to")));
}

/// A TV driver that keeps its speed and counts its decisions in `calls`; it fails at its third decision of
/// an episode with `fails`, and sets `stop` at the fifth decision overall with `stops`.
#[derive(Clone)]
struct CountingDriver {
    calls: Arc<AtomicUsize>,
    in_episode: usize,
    fails: bool,
    stop: Option<Arc<AtomicBool>>,
}

impl env::Driver for CountingDriver {
    fn name(&self) -> &str {
        "counting"
    }
    fn reset(&mut self, _: &env::DrivingTask, _: &Road) {
        self.in_episode = 0;
    }
    fn act(&mut self, _: &env::DriverContext<'_>) -> Result<env::DriverDecision, env::EnvError> {
        self.in_episode += 1;
        if self.calls.fetch_add(1, Ordering::SeqCst) + 1 == 5 {
            if let Some(stop) = &self.stop {
                stop.store(true, Ordering::SeqCst);
            }
        }
        if self.fails && self.in_episode == 3 {
            return Err(env::EnvError::driver("TV", "third decision"));
        }
        Ok(env::DriverDecision::input(ControlInput::new(0.0, 0.0)))
    }
    fn clone_box(&self) -> Box<dyn env::Driver> {
        Box::new(self.clone())
    }
}

fn counting_registry(driver: CountingDriver) -> env::DriverRegistry {
    let factory: env::DriverFactory =
        Arc::new(move |_: &env::SimConfig, _: env::Role| Ok(Box::new(driver.clone()) as Box<dyn env::Driver>));
    let mut registry = env::DriverRegistry::new();
    registry.register("counting", factory).unwrap();
    registry
}

/// `run` of the evaluation of the MPC EV against `driver` as the TV over `seeds` (and the paper scenario
/// with `include_paper`), `steps` each, on a pool of two threads.
fn against_counting_tv<R: Send>(
    driver: CountingDriver,
    seeds: &[u64],
    steps: usize,
    include_paper: bool,
    run: impl Fn(&env::evaluation::Evaluation<'_>) -> R + Send + Sync,
) -> R {
    let registry = counting_registry(driver);
    let (config, mpc, counting) =
        (env::SimConfig::default(), env::DriverKind::Mpc.into(), env::DriverName::from("counting"));
    let evaluation = env::evaluation::Evaluation {
        config: &config,
        ev: &mpc,
        tv: &counting,
        registry: &registry,
        seeds,
        steps,
        include_paper,
    };
    rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(|| run(&evaluation))
}

#[test]
fn an_evaluation_reports_the_first_failing_episode_in_seed_order_whichever_thread_met_it() {
    let driver = CountingDriver { calls: Arc::new(AtomicUsize::new(0)), in_episode: 0, fails: true, stop: None };
    let seeds: Vec<u64> = (7..39).collect();
    against_counting_tv(driver, &seeds, 10, false, |evaluation| {
        for _ in 0..8 {
            let error = evaluation.run(|| {}).expect_err("every episode fails").to_string();
            assert!(error.contains("third decision") && error.contains("seed 7)"), "{error}");
        }
    });
}

#[test]
fn a_stopped_evaluation_ends_within_a_control_period_of_each_episode_under_way() {
    let (calls, stop) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicBool::new(false)));
    let driver = CountingDriver { calls: calls.clone(), in_episode: 0, fails: false, stop: Some(stop.clone()) };
    let seeds: Vec<u64> = (0..16).collect();
    let result = against_counting_tv(driver, &seeds, 50, true, |evaluation| evaluation.run_until(&stop, || {}));
    assert!(matches!(&result, Err(env::EnvError::State(m)) if m.contains("stopped")), "{result:?}");
    // The fifth decision sets the flag; each of the two threads takes at most one more step.
    assert!(calls.load(Ordering::SeqCst) <= 5 + 2, "{} decisions after the stop", calls.load(Ordering::SeqCst));
}
