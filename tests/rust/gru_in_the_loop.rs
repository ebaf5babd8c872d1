//! The shipped GRU inside the EV's MPC: the paper scenario, and 200 randomised scenarios with the
//! defensive preset (issue 5's target: no collision).

use env::evaluation::Evaluation;
use env::{rollout, DriverKind, DriverRegistry, MpcConfig, Scenario, SimConfig, Simulation};

/// Collisions and off-road episodes of `ev` over seeds `0..episodes` (50 steps each, in parallel).
fn failures(config: &SimConfig, ev: DriverKind, episodes: u64) -> (usize, usize) {
    let seeds: Vec<u64> = (0..episodes).collect();
    let (ev, tv) = (ev.into(), DriverKind::Mpc.into());
    let registry = DriverRegistry::new();
    let evaluation =
        Evaluation { config, ev: &ev, tv: &tv, registry: &registry, seeds: &seeds, steps: 50, include_paper: false };
    let metrics = evaluation.run(|| {}).unwrap();
    (metrics.iter().filter(|m| m.collision).count(), metrics.iter().filter(|m| m.off_road).count())
}

#[test]
fn gru_mpc_avoids_the_tv_in_the_paper_scenario() {
    let mut sim = Simulation::with_drivers(SimConfig::default(), DriverKind::GruMpc, DriverKind::Mpc).unwrap();
    sim.reset_to(Scenario::paper()).unwrap();
    let t = rollout(&mut sim, 11).unwrap();
    assert!(!t.collision && t.min_distance_m > 0.0, "min distance {}", t.min_distance_m);
    assert_eq!(t.tv_predictions.len(), 11);
    assert!(t.tv_predictions.iter().all(|p| p.len() == 10));
    // The GRU's predictions become consistent with the TV's true trajectory as the manoeuvre unfolds
    // (paper Fig. 3): the 1 s-ahead error at the last step is far below the first step's.
    let error_1s = |k: usize| {
        let p = t.tv_predictions[k][4];
        let truth = t.tv_states.get(k + 5).map(|s| s.position());
        truth.map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
    };
    let (early, late) = (error_1s(1).unwrap(), error_1s(6).unwrap());
    assert!(late < 0.5 * early, "1 s-ahead error {early} m at step 1, {late} m at step 6");
}

#[test]
fn defensive_gru_mpc_neither_collides_nor_leaves_the_road_over_200_scenarios() {
    let config = SimConfig { ev_mpc: MpcConfig::defensive(), ..SimConfig::default() };
    assert_eq!(failures(&config, DriverKind::GruMpc, 200), (0, 0), "(collisions, off-road)");
}

#[test]
fn with_the_paper_preset_the_safety_constraint_removes_most_collisions() {
    let config = SimConfig::default();
    let (with_gru, _) = failures(&config, DriverKind::GruMpc, 100);
    let (without_constraint, _) = failures(&config, DriverKind::Mpc, 100);
    assert!(
        without_constraint >= 10 && 4 * with_gru <= without_constraint,
        "GRU-MPC {with_gru}, no constraint {without_constraint} collisions"
    );
}
