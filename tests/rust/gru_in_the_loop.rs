//! The shipped GRU inside the EV's MPC: the paper scenario and 200 randomised scenarios against the
//! constant-velocity MPC (SPEC 5, issue targets).

use env::{rollout, BatchSimulation, DriverKind, Scenario, SimConfig, Simulation};

fn collisions(ev: DriverKind, episodes: u64) -> usize {
    let seeds: Vec<u64> = (0..episodes).collect();
    let mut batch = BatchSimulation::from_fn(16, |_| Simulation::with_drivers(SimConfig::default(), ev, DriverKind::Mpc)).unwrap();
    let mut count = 0;
    for chunk in seeds.chunks(16) {
        if chunk.len() < batch.len() {
            batch = BatchSimulation::from_fn(chunk.len(), |_| Simulation::with_drivers(SimConfig::default(), ev, DriverKind::Mpc)).unwrap();
        }
        count += batch.rollout(chunk, 50).unwrap().into_iter().filter(|t| t.as_ref().unwrap().collision).count();
    }
    count
}

#[test]
fn gru_mpc_avoids_the_tv_in_the_paper_scenario() {
    let mut sim = Simulation::with_drivers(SimConfig::default(), DriverKind::GruMpc, DriverKind::Mpc).unwrap();
    sim.reset_to(Scenario::paper()).unwrap();
    let t = rollout(&mut sim, 11).unwrap();
    assert!(!t.collision && t.min_rectangle_distance > 0.0, "min distance {}", t.min_rectangle_distance);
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
fn gru_mpc_collides_no_more_often_than_constant_velocity_mpc_over_200_scenarios() {
    let gru = collisions(DriverKind::GruMpc, 200);
    let cv = collisions(DriverKind::CvMpc, 200);
    eprintln!("collisions over 200 seeded scenarios: GRU-MPC {gru}, CV-MPC {cv}");
    assert!(gru <= cv, "GRU-MPC {gru} collisions, CV-MPC {cv}");
}
