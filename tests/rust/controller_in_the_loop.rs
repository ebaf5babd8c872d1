//! The controller's model against the env's plant, and the env's drivers against direct MPC calls.

use controller::{DiscreteLinearModel, Mpc, MpcConfig, MpcRequest};
use env::{ControlInput, DriverKind, Role, Scenario, SimConfig, Simulation};

/// The paper's linearised model (around `(xi_0, u = 0)`) predicts the env's RK4 plant well for gentle
/// inputs over one control period, and poorly at the steering limit the paper's weights drive the TV to
/// (a documented consequence of the paper's numbers).
#[test]
fn linearised_model_matches_the_plant_for_gentle_inputs_only() {
    let config = SimConfig::default();
    let one_step_error = |u: ControlInput| {
        let mut sim = Simulation::with_drivers(config.clone(), DriverKind::External, DriverKind::External).unwrap();
        sim.reset_to(Scenario::paper()).unwrap();
        let start = sim.state(Role::Tv);
        let record = sim.step(Some(ControlInput::ZERO), Some(u)).unwrap();
        let linear = DiscreteLinearModel::around(&config.vehicle, &start.to_vector(), config.control_period_s);
        let predicted = linear.step(&start.to_vector(), &u.to_vector());
        (predicted - record.tv_state.to_vector()).norm()
    };
    // Euler discretisation misses a T^2 / 2 = 0.02 m of x and a similar heading-induced y term.
    assert!(one_step_error(ControlInput::new(1.0, 0.02)) < 0.05);
    let at_limit = one_step_error(ControlInput::new(0.9, 0.52));
    assert!(at_limit > 0.5 && at_limit < 2.0, "{at_limit}");
}

/// The TV driver in the simulation is exactly the controller's MPC on the TV's state.
#[test]
fn tv_driver_applies_the_first_input_of_the_mpc_plan() {
    let mut sim = Simulation::with_drivers(SimConfig::default(), DriverKind::External, DriverKind::Mpc).unwrap();
    sim.reset_to(Scenario::paper()).unwrap();
    let plan =
        Mpc::new(MpcConfig::default()).unwrap().solve(&MpcRequest::new(sim.state(Role::Tv), 7.875, 20.0)).unwrap();
    let record = sim.step(Some(ControlInput::ZERO), None).unwrap();
    assert!((record.tv_input.steer - plan.first_input().steer).abs() < 1e-6);
    assert!((record.tv_input.accel - plan.first_input().accel).abs() < 1e-6);
}

/// The EV driver in the simulation is exactly an MPC call on the constant-velocity prediction.
#[test]
fn cv_mpc_driver_equals_a_direct_mpc_call_on_the_cv_prediction() {
    let mut sim = Simulation::with_drivers(SimConfig::default(), DriverKind::CvMpc, DriverKind::Mpc).unwrap();
    sim.reset(Some(9)).unwrap();
    for _ in 0..5 {
        sim.step(None, None).unwrap();
    }
    let ev = sim.state(Role::Ev);
    let tv = sim.state(Role::Tv);
    let lane_y = sim.config().road.lane_center(sim.scenario().unwrap().ev_task.lane);
    let record = sim.step(None, None).unwrap();
    let prediction = record.ev_prediction_of_tv.clone().unwrap();
    for (k, p) in prediction.iter().enumerate() {
        let d = (k + 1) as f64 * 0.2 * tv.v;
        assert!((p[0] - (tv.x + d * tv.psi.cos())).abs() < 1e-9 && (p[1] - (tv.y + d * tv.psi.sin())).abs() < 1e-9);
    }
    // A fresh MPC differs from the driver's persistent one only through clarabel's equilibration.
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    let direct = mpc.solve(&MpcRequest::new(ev, lane_y, 20.0).with_tv_positions(&prediction)).unwrap();
    assert!((direct.first_input().accel - record.ev_input.accel).abs() < 1e-5);
    assert!((direct.first_input().steer - record.ev_input.steer).abs() < 1e-5);
}
