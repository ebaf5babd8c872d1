//! The seeded scenario distribution's gap acceptance (MOBIL's safety criterion on the TV's cut-in) and
//! MPC presets in configs.

use env::{GapAcceptance, MpcConfig, Scenario, SimConfig, Simulation, DriverKind};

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
fn every_sampled_cut_in_is_acceptable_and_rejected_ones_move_or_become_lane_keeping() {
    let config = SimConfig::default();
    let [lo, hi] = config.scenario.lane_change_start;
    let g = config.scenario.gap_acceptance.unwrap();
    let (mut kept, mut moved, mut dropped) = (0, 0, 0);
    for seed in 0..500 {
        let planned = sampled(None, seed);
        let actual = sampled(Some(g), seed);
        // Same draws: everything but the TV's lane-change plan is identical.
        assert_eq!((actual.ev_start, actual.tv_start, actual.ev_task), (planned.ev_start, planned.tv_start, planned.ev_task));
        assert_eq!(actual.tv_task.reference_speed, planned.tv_task.reference_speed);
        let (ev_v, tv_v) = (planned.ev_start.v, planned.tv_start.v);
        let gap_at = |t: f64| planned.tv_start.x - planned.ev_start.x + (tv_v - ev_v) * t;
        let cuts_in = |s: &Scenario| s.tv_task.target_lane == s.ev_task.lane;
        if !cuts_in(&planned) {
            assert_eq!(actual, planned, "seed {seed}");
            continue;
        }
        if cuts_in(&actual) {
            let t = actual.tv_task.lane_change_start_s;
            assert!((lo..=hi).contains(&t), "seed {seed}: start {t}");
            assert!(g.accepts(gap_at(t) + 1e-9, ev_v, tv_v, LENGTH_M), "seed {seed}: gap {} at {t} s", gap_at(t));
            if t == planned.tv_task.lane_change_start_s {
                kept += 1;
            } else {
                moved += 1;
                assert!(!g.accepts(gap_at(planned.tv_task.lane_change_start_s), ev_v, tv_v, LENGTH_M), "seed {seed}");
            }
        } else {
            // The gap is linear in time: unacceptable at both ends of the range means at every time in it.
            assert!(!g.accepts(gap_at(lo), ev_v, tv_v, LENGTH_M) && !g.accepts(gap_at(hi), ev_v, tv_v, LENGTH_M), "seed {seed}");
            assert_eq!(actual.tv_task.target_lane, actual.tv_task.lane);
            dropped += 1;
        }
    }
    eprintln!("cut-ins over 500 seeds: {kept} as drawn, {moved} moved, {dropped} dropped");
    assert!(kept > 200 && moved > 0 && dropped > 0, "{kept} as drawn, {moved} moved, {dropped} dropped");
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
