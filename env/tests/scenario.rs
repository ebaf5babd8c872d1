//! The seeded scenario distribution's gap acceptance (MOBIL's safety criterion on the TV's cut-in) and
//! MPC presets in configs.

use env::{first_control_step_at_or_after, DriverKind, GapAcceptance, MpcConfig, Scenario, SimConfig, Simulation};

const LENGTH_M: f64 = 5.0;

#[test]
fn gap_acceptance_matches_hand_computed_cases() {
    let g = GapAcceptance::default();
    // EV 20 m/s, TV 18 m/s: needs 5 (length) + 2 (gap) + 2^2 / (2 * 4) = 7.5 m centre to centre.
    assert!(g.accepts(7.5, 20.0, 18.0, LENGTH_M));
    assert!(!g.accepts(7.49, 20.0, 18.0, LENGTH_M));
    // A faster TV imposes no braking: 7 m.
    assert!(g.accepts(7.0, 18.0, 20.0, LENGTH_M));
    assert!(!g.accepts(6.99, 18.0, 20.0, LENGTH_M));
    // A TV beside or behind the EV never cuts in.
    assert!(!g.accepts(0.0, 10.0, 30.0, LENGTH_M));
}

#[test]
fn the_paper_scenario_satisfies_the_gap_acceptance() {
    let p = Scenario::paper();
    assert!(GapAcceptance::default().accepts(p.tv_start.x - p.ev_start.x, p.ev_start.v, p.tv_start.v, LENGTH_M));
}

fn sampled(acceptance: Option<GapAcceptance>, seed: u64) -> Scenario {
    let mut config = SimConfig::default();
    config.scenario.gap_acceptance = acceptance;
    let mut sim = Simulation::with_drivers(config, DriverKind::ConstantSpeed, DriverKind::ConstantSpeed).unwrap();
    sim.reset(Some(seed)).unwrap().clone()
}

#[test]
fn every_sampled_cut_in_is_acceptable_when_it_begins_and_rejected_ones_move_to_the_nearest_step_or_go() {
    let config = SimConfig::default();
    let [lo, hi] = config.scenario.lane_change_start;
    let period = config.control_period_s;
    let steps_in_range: Vec<f64> = (0..=10).map(|k| k as f64 * period).filter(|t| (lo..=hi).contains(t)).collect();
    assert_eq!(steps_in_range.len(), 11, "0, 0.2, .., 2 s");
    let g = config.scenario.gap_acceptance.unwrap();
    let (mut kept, mut moved, mut dropped) = (0, 0, 0);
    for seed in 0..500 {
        let planned = sampled(None, seed);
        let actual = sampled(Some(g), seed);
        // Same draws: everything but the TV's lane-change plan is identical.
        assert_eq!(
            (actual.ev_start, actual.tv_start, actual.ev_task),
            (planned.ev_start, planned.tv_start, planned.ev_task)
        );
        assert_eq!(actual.tv_task.reference_speed, planned.tv_task.reference_speed);
        let (ev_v, tv_v) = (planned.ev_start.v, planned.tv_start.v);
        let acceptable =
            |t: f64| g.accepts(planned.tv_start.x - planned.ev_start.x + (tv_v - ev_v) * t, ev_v, tv_v, LENGTH_M);
        let cuts_in = |s: &Scenario| s.tv_task.target_lane == s.ev_task.lane;
        if !cuts_in(&planned) {
            assert_eq!(actual, planned, "seed {seed}");
            continue;
        }
        let planned_start = planned.tv_task.lane_change_start_s;
        if cuts_in(&actual) {
            let t = actual.tv_task.lane_change_start_s;
            assert!((lo..=hi).contains(&t), "seed {seed}: start {t}");
            // Checked where the drivers really begin the manoeuvre.
            assert!(acceptable(first_control_step_at_or_after(t, period)), "seed {seed}: starts at {t} s");
            if t == planned_start {
                kept += 1;
            } else {
                moved += 1;
                assert!(!acceptable(first_control_step_at_or_after(planned_start, period)), "seed {seed}");
                let nearer =
                    steps_in_range.iter().filter(|&&s| (s - planned_start).abs() < (t - planned_start).abs() - 1e-12);
                assert!(
                    nearer.clone().all(|&s| !acceptable(s)),
                    "seed {seed}: {t} s is not the nearest acceptable step"
                );
            }
        } else {
            assert!(steps_in_range.iter().all(|&s| !acceptable(s)), "seed {seed} dropped with an acceptable step");
            assert_eq!(actual.tv_task.target_lane, actual.tv_task.lane);
            dropped += 1;
        }
    }
    // The README quotes these counts.
    assert_eq!((kept, moved, dropped), (355, 45, 8), "cut-ins over 500 seeds: as drawn, moved, dropped");
}

#[test]
fn mpc_configs_can_be_given_by_preset_name() {
    let c: SimConfig = serde_json::from_str(r#"{"ev_mpc": "defensive", "tv_mpc": "comfort"}"#).unwrap();
    assert_eq!(c.ev_mpc, MpcConfig::defensive());
    assert_eq!(c.tv_mpc, MpcConfig::comfort());
    let err = serde_json::from_str::<SimConfig>(r#"{"ev_mpc": "reckless"}"#).unwrap_err().to_string();
    assert!(err.contains("reckless") && err.contains("defensive"), "{err}");
    let err = serde_json::from_str::<SimConfig>(r#"{"ev_mpc": {"horizn": 3}}"#).unwrap_err().to_string();
    assert!(err.contains("horizn"), "{err}");
    let c: SimConfig = serde_json::from_str(r#"{"scenario": {"gap_acceptance": null}}"#).unwrap();
    assert_eq!(c.scenario.gap_acceptance, None);
}
