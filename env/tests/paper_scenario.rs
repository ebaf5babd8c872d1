//! The paper's scenario (Sec. IV-B) with the constant-velocity-MPC EV and the lane-changing TV-MPC.

use env::{rollout, DriverKind, Scenario, SimConfig, Simulation, Trajectory};

fn paper_trajectory(ev: DriverKind) -> Trajectory {
    let mut sim = Simulation::with_drivers(SimConfig::default(), ev, DriverKind::Mpc).unwrap();
    sim.reset_to(Scenario::paper()).unwrap();
    rollout(&mut sim, 11).unwrap()
}

#[test]
fn paper_scenario_has_no_collision_and_the_ev_brakes_then_recovers() {
    let t = paper_trajectory(DriverKind::CvMpc);
    assert_eq!(t.ev_states.len(), 12);
    assert!(!t.collision);
    assert!(t.min_rectangle_distance > 0.0);
    let speeds: Vec<f64> = t.ev_states.iter().map(|s| s.v).collect();
    let (argmin, vmin) = speeds.iter().copied().enumerate().fold((0, f64::INFINITY), |a, (i, v)| if v < a.1 { (i, v) } else { a });
    assert!(vmin < 19.5, "EV must decelerate below 19.5 m/s, min speed {vmin}");
    assert!(argmin < 11 && speeds[11] > vmin + 0.2, "EV must accelerate again after braking: {speeds:?}");
    let tv_final = t.tv_states.last().unwrap();
    assert!((tv_final.y - 7.875).abs() < 0.3, "TV must end in the middle lane, y = {}", tv_final.y);
}

#[test]
fn paper_scenario_is_deterministic_to_the_byte() {
    let a = serde_json::to_string(&paper_trajectory(DriverKind::CvMpc)).unwrap();
    let b = serde_json::to_string(&paper_trajectory(DriverKind::CvMpc)).unwrap();
    assert_eq!(a, b);
}

#[test]
fn oracle_mpc_sees_the_tv_true_future() {
    let t = paper_trajectory(DriverKind::OracleMpc);
    assert!(!t.collision);
    // The oracle's first prediction is the TV's actual trajectory (both run the same TV-MPC).
    for k in 0..10 {
        let predicted = t.tv_predictions[0][k];
        let actual = t.tv_states[k + 1].position();
        assert!((predicted[0] - actual[0]).abs() < 1e-5 && (predicted[1] - actual[1]).abs() < 1e-5, "k={k} {predicted:?} vs {actual:?}");
    }
}
