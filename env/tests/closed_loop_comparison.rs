//! The paper's claim in closed loop, on scenarios never used to tune anything (seeds 10000..10199): the
//! EV-MPC fed the shipped GRU's prediction against the same MPC fed constant velocity.

use env::evaluation::{DriverSummary, Evaluation, PredictionPhase};
use env::{DriverKind, MpcConfig, SimConfig};

const SEEDS: std::ops::Range<u64> = 10_000..10_200;
const STEPS: usize = 50;

fn summary(preset: &str, ev: DriverKind) -> DriverSummary {
    let config = SimConfig { ev_mpc: MpcConfig::preset(preset).unwrap(), ..SimConfig::default() };
    let seeds: Vec<u64> = SEEDS.collect();
    let episodes = Evaluation {
        config: &config,
        ev: &ev.into(),
        tv: &DriverKind::Mpc.into(),
        registry: &env::DriverRegistry::new(),
        seeds: &seeds,
        steps: STEPS,
        include_paper: false,
    }
    .run(|| {})
    .unwrap();
    DriverSummary::from_episodes(ev.as_str(), &episodes)
}

/// With the defensive preset the GRU-MPC is collision- and off-road-free and strictly safer than the
/// CV-MPC in the worst case. With the paper's preset (cheap steering: the EV swerves, and its outcomes
/// flip with any change of the prediction) only the collision rate is compared: its off-road rate is
/// higher than CV's on these seeds (docs/results.md says so).
#[test]
fn gru_mpc_is_at_least_as_safe_as_cv_mpc_and_strictly_safer_in_the_worst_case() {
    for preset in ["defensive", "paper"] {
        let (gru, cv) = (summary(preset, DriverKind::GruMpc), summary(preset, DriverKind::CvMpc));
        let context = format!("{preset}: gru {gru:?}\ncv {cv:?}");
        assert!(gru.collision_rate <= cv.collision_rate, "{context}");
        if preset == "defensive" {
            assert_eq!((gru.collision_rate, gru.off_road_rate, cv.off_road_rate), (0.0, 0.0, 0.0), "{context}");
            assert!(gru.worst_min_ellipse_value > cv.worst_min_ellipse_value, "{context}");
            assert!(gru.worst_min_distance_m > cv.worst_min_distance_m, "{context}");
        }
        // Where a prediction can know (after the onset) the GRU is far better; before it, no history
        // shows the manoeuvre and both are equally wrong.
        let after = PredictionPhase::FirstSecondAfterOnset as usize;
        for h in 0..3 {
            let (g, c) = (gru.prediction_errors.rmse(after, h), cv.prediction_errors.rmse(after, h));
            assert!(g <= 0.1 * c, "{preset}: after the onset, horizon {h}: gru {g} vs cv {c}");
        }
        assert!(gru.prediction_rmse_2s_m <= 0.5 * cv.prediction_rmse_2s_m, "{context}");
    }
}
