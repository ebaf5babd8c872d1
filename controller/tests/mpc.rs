//! Behaviour of the MPC through its public API: validation, fallbacks, soft bounds, linearisation modes.

use controller::{
    ControllerError, LinearizationMode, Mpc, MpcConfig, MpcRequest, MpcStatus, QpBackendKind, SafetyEllipse,
    SolverConfig, VehicleState,
};

const EV: VehicleState = VehicleState::new(28.0, 7.875, 0.0, 20.0);

fn merging_tv() -> Vec<[f64; 2]> {
    (1..=10).map(|k| [36.0 + 3.6 * k as f64, (2.625 + 0.8 * k as f64).min(7.875)]).collect()
}

#[test]
fn lane_keeping_at_reference_needs_no_input() {
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    let sol = mpc.solve(&MpcRequest::new(EV, 7.875, 20.0)).unwrap();
    assert_eq!(sol.status, MpcStatus::Solved);
    assert_eq!(sol.states.len(), 11);
    assert_eq!(sol.inputs.len(), 10);
    for u in &sol.inputs {
        assert!(u.accel.abs() < 1e-5 && u.steer.abs() < 1e-5, "{u:?}");
    }
    assert!(sol.safety_slacks.is_empty());
}

#[test]
fn merging_tv_ahead_makes_the_ev_brake() {
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    let tv = merging_tv();
    let sol = mpc.solve(&MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv)).unwrap();
    assert_eq!(sol.status, MpcStatus::Solved);
    assert!(sol.first_input().accel < -1.0, "{:?}", sol.first_input());
    let unconstrained = Mpc::new(MpcConfig::default()).unwrap().solve(&MpcRequest::new(EV, 7.875, 20.0)).unwrap();
    assert!(unconstrained.first_input().accel.abs() < 1e-5);
}

#[test]
fn default_tolerance_result_matches_tight_solve() {
    let tv = merging_tv();
    let request = MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv);
    let loose = Mpc::new(MpcConfig::default()).unwrap().solve(&request).unwrap();
    let tight =
        Mpc::new(MpcConfig { solver: SolverConfig::tight(), ..MpcConfig::default() }).unwrap().solve(&request).unwrap();
    for (a, b) in loose.inputs.iter().zip(&tight.inputs) {
        assert!((a.accel - b.accel).abs() < 1e-5 && (a.steer - b.steer).abs() < 1e-5, "{a:?} vs {b:?}");
    }
}

#[test]
fn a_state_or_reference_no_vehicle_can_have_is_an_error_naming_the_field() {
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    let state = |x, y, psi, v| VehicleState::new(x, y, psi, v);
    for (request, field) in [
        (MpcRequest::new(state(0.0, f64::NAN, 0.0, 10.0), 7.875, 20.0), "state"),
        (MpcRequest::new(state(1e300, 7.875, 0.0, 10.0), 7.875, 20.0), "state"),
        (MpcRequest::new(state(0.0, 7.875, 100.0, 10.0), 7.875, 20.0), "state"),
        (MpcRequest::new(state(0.0, 7.875, 0.0, -1.0), 7.875, 20.0), "state"),
        (MpcRequest::new(state(0.0, 7.875, 0.0, 1e300), 7.875, 20.0), "state"),
        (MpcRequest::new(EV, 1e200, 20.0), "y_ref"),
        (MpcRequest::new(EV, 7.875, -5.0), "v_ref"),
        (MpcRequest::new(EV, 7.875, 1e300), "v_ref"),
    ] {
        let err = mpc.solve(&request).unwrap_err();
        assert!(matches!(&err, ControllerError::InvalidRequest { field: f, .. } if f == field), "{request:?}: {err}");
    }
    let edge = state(-controller::MAX_POSITION_M, 7.875, -std::f64::consts::PI, controller::MAX_STATE_SPEED_M_S);
    assert!(
        mpc.solve(&MpcRequest::new(edge, 7.875, controller::MAX_SPEED_M_S)).is_ok(),
        "the bounds themselves are accepted"
    );
}

#[test]
fn wrong_number_of_tv_positions_is_rejected() {
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    let tv = vec![[0.0, 0.0]; 3];
    let err = mpc.solve(&MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv)).unwrap_err();
    assert!(matches!(&err, ControllerError::InvalidRequest { field, .. } if field == "tv_positions"), "{err}");
    // Infinite, and finite but so far away that the constraint's squares would overflow.
    for far in [f64::INFINITY, 1e300, -2.0 * controller::MAX_POSITION_M] {
        let mut bad = merging_tv();
        bad[4][1] = far;
        let err = mpc.solve(&MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&bad)).unwrap_err();
        assert!(matches!(&err, ControllerError::InvalidRequest { field, .. } if field == "tv_positions"), "{err}");
    }
    let mut edge = merging_tv();
    edge[4][1] = controller::MAX_POSITION_M;
    assert!(
        mpc.solve(&MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&edge)).is_ok(),
        "the bound itself is accepted"
    );
}

#[test]
fn state_outside_the_bounds_still_solves_with_positive_slack() {
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    // Off the road and faster than v_max: the soft bounds keep the QP feasible.
    let sol = mpc.solve(&MpcRequest::new(VehicleState::new(0.0, -3.0, 0.0, 75.0), 7.875, 20.0)).unwrap();
    assert_eq!(sol.status, MpcStatus::Solved);
    assert!(sol.state_bound_slacks[0][0] > 0.1, "y slack {:?}", sol.state_bound_slacks[0]);
    assert!(sol.state_bound_slacks[0][2] > 0.1, "v slack {:?}", sol.state_bound_slacks[0]);
    assert!(sol.first_input().accel < -8.9, "must brake hard, got {:?}", sol.first_input());
}

#[test]
fn failed_solves_shift_the_last_solved_plan_until_it_runs_out_then_brake() {
    let clarabel = |max_iter| {
        let mut c = MpcConfig::default();
        c.solver.backend = QpBackendKind::Clarabel;
        c.solver.max_iter = max_iter;
        c
    };
    let mut mpc = Mpc::new(clarabel(200)).unwrap();
    let tv = merging_tv();
    let request = MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv);
    let first = mpc.solve(&request).unwrap();
    assert_eq!(first.status, MpcStatus::Solved);
    mpc.set_config(clarabel(1)).unwrap();
    // Each failed call shifts the solved plan by one more step (its last input repeated) ...
    for shift in 1..10 {
        let fallback = mpc.solve(&request).unwrap();
        assert_eq!(fallback.status, MpcStatus::FallbackShiftedPlan, "shift {shift}");
        assert_eq!(fallback.solver_status, "MaxIterations");
        assert_eq!(fallback.inputs[..10 - shift], first.inputs[shift..], "shift {shift}");
        assert!(fallback.inputs[10 - shift..].iter().all(|u| *u == first.inputs[9]));
        assert_eq!(fallback.states.len(), 11);
        assert!(fallback.objective.is_nan());
    }
    // ... until the plan solved N - 1 calls ago is used up: then the MPC brakes.
    let braking = mpc.solve(&request).unwrap();
    assert_eq!(braking.status, MpcStatus::FallbackBraking);
    assert!(braking.inputs.iter().all(|u| u.accel == -9.0 && u.steer == 0.0));
    assert!(braking.states[10].v < EV.v - 17.0);
}

#[test]
fn clarabel_stands_in_when_the_condensed_backend_does_not_converge() {
    let mut config = MpcConfig::default();
    config.solver.condensed.max_dual_iterations = 0;
    config.solver.max_iter = 2; // too few for either backend
    let mut mpc = Mpc::new(config).unwrap();
    let solution = mpc.solve(&MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&merging_tv())).unwrap();
    // clarabel got the same two iterations and failed too: the call falls back, and says who tried.
    assert_eq!(solution.clarabel_stand_ins, 1);
    assert_eq!(solution.status, MpcStatus::FallbackBraking);
    // A successful stand-in (degenerate optima the condensed backend cannot verify) is checked on the
    // random requests of `tests/backends.rs`.
}

#[test]
fn objective_is_the_full_cost_of_eq_2a_including_the_initial_state_term() {
    // EV 2 m off its reference lane and 3 m/s slow: the k = 0 term is 0.1 * 4 + 1 * 9 = 9.4.
    let state = VehicleState::new(0.0, 5.875, 0.0, 17.0);
    for backend in [QpBackendKind::Condensed, QpBackendKind::Clarabel] {
        let config = MpcConfig { solver: SolverConfig { backend, ..SolverConfig::tight() }, ..MpcConfig::default() };
        let sol = Mpc::new(config.clone()).unwrap().solve(&MpcRequest::new(state, 7.875, 20.0)).unwrap();
        let w = &config.weights;
        let mut cost = 0.0;
        for (k, xi) in sol.states.iter().enumerate() {
            let q = if k == 10 { &w.terminal } else { &w.state };
            let x_ref = k as f64 * 0.2 * 20.0;
            cost += q[0] * (xi.x - x_ref).powi(2)
                + q[1] * (xi.y - 7.875).powi(2)
                + q[2] * xi.psi.powi(2)
                + q[3] * (xi.v - 20.0).powi(2);
        }
        cost += sol.inputs.iter().map(|u| w.input[0] * u.accel.powi(2) + w.input[1] * u.steer.powi(2)).sum::<f64>();
        assert!((sol.objective - cost).abs() < 1e-9 * cost, "{backend:?}: {} vs {cost}", sol.objective);
        assert!(cost > 9.4);
    }
}

#[test]
fn explicit_linearization_points_override_the_mode() {
    let tv = merging_tv();
    let request = MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv);
    let default = Mpc::new(MpcConfig::default()).unwrap().solve(&request).unwrap();
    let points = default.linearization_points.clone();
    let explicit = Mpc::new(MpcConfig::default()).unwrap().solve(&request.with_linearization_points(&points)).unwrap();
    assert_eq!(default.inputs, explicit.inputs);
    // Points far above the TV give different (looser) half-planes and a different plan.
    let above: Vec<[f64; 2]> = tv.iter().map(|p| [p[0], p[1] + 5.0]).collect();
    let other = Mpc::new(MpcConfig::default()).unwrap().solve(&request.with_linearization_points(&above)).unwrap();
    assert_ne!(other.inputs, default.inputs);
    assert_eq!(other.linearization_points, above);
}

#[test]
fn previous_plan_mode_uses_the_time_aligned_previous_plan() {
    let mut config = MpcConfig::default();
    config.safety.linearization = LinearizationMode::PreviousPlan;
    let mut mpc = Mpc::new(config).unwrap();
    let tv = merging_tv();
    let first = mpc.solve(&MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv)).unwrap();
    // First call: constant-speed points.
    assert_eq!(first.linearization_points[0], [32.0, 7.875]);
    let second = mpc.solve(&MpcRequest::new(first.states[1], 7.875, 20.0).with_tv_positions(&tv)).unwrap();
    for k in 1..10 {
        assert_eq!(second.linearization_points[k - 1], first.states[k + 1].position());
    }
}

#[test]
fn sqp_refinements_relinearise_at_the_new_plan() {
    let tv = merging_tv();
    let request = MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv);
    let mut config = MpcConfig::default();
    config.safety.sqp_iterations = 2;
    let refined = Mpc::new(config).unwrap().solve(&request).unwrap();
    let single = Mpc::new(MpcConfig::default()).unwrap().solve(&request).unwrap();
    assert_eq!(refined.status, MpcStatus::Solved);
    assert!(refined.iterations > single.iterations);
    // The last pass was linearised at the plan of the pass before it, not at constant-speed points.
    assert_ne!(refined.linearization_points, single.linearization_points);
    let ellipse = SafetyEllipse::default();
    for k in 1..=10 {
        let e = ellipse.value(refined.states[k].position(), tv[k - 1]);
        assert!(e > 0.9, "step {k}: refined plan enters the ellipse (e = {e})");
    }
}

#[test]
fn comfort_preset_steers_gently() {
    let mut paper = Mpc::new(MpcConfig::paper()).unwrap();
    let mut comfort = Mpc::new(MpcConfig::comfort()).unwrap();
    let tv_state = VehicleState::new(36.0, 2.625, 0.0, 18.0);
    let request = MpcRequest::new(tv_state, 7.875, 20.0);
    let steer_paper = paper.solve(&request).unwrap().first_input().steer;
    let steer_comfort = comfort.solve(&request).unwrap().first_input().steer;
    assert!((steer_paper - 0.52).abs() < 1e-4, "paper preset saturates steering, got {steer_paper}");
    // Lateral acceleration v^2 tan(delta) / L within 4 m/s^2 at 18 m/s.
    assert!(18.0_f64.powi(2) * steer_comfort.tan() / 3.0 <= 4.0 + 1e-6, "comfort steer {steer_comfort}");
    assert!(steer_comfort > 0.0);
}

/// A named change that makes a config invalid.
type BadField = (&'static str, Box<dyn Fn(&mut MpcConfig)>);

#[test]
fn every_config_field_is_validated_by_name() {
    let cases: Vec<BadField> = vec![
        ("horizon", Box::new(|c| c.horizon = 0)),
        ("dt", Box::new(|c| c.dt = Some(-0.1))),
        ("vehicle.l_front", Box::new(|c| c.vehicle.l_front = 0.0)),
        ("vehicle.l_rear", Box::new(|c| c.vehicle.l_rear = f64::NAN)),
        ("weights.state[1]", Box::new(|c| c.weights.state[1] = -1.0)),
        ("weights.terminal[3]", Box::new(|c| c.weights.terminal[3] = f64::INFINITY)),
        ("weights.input[0]", Box::new(|c| c.weights.input[0] = 0.0)),
        ("weights.input_rate[1]", Box::new(|c| c.weights.input_rate[1] = -2.0)),
        ("bounds.y_min", Box::new(|c| c.bounds.y_min = Some(20.0))),
        ("bounds.psi_max", Box::new(|c| c.bounds.psi_max = 0.0)),
        ("bounds.v_min", Box::new(|c| c.bounds.v_min = 80.0)),
        ("bounds.accel_min", Box::new(|c| c.bounds.accel_min = 7.0)),
        ("bounds.v_min", Box::new(|c| c.bounds.v_min = -10.0)),
        ("bounds.accel_min", Box::new(|c| c.bounds.accel_min = 0.5)),
        ("bounds.steer_max", Box::new(|c| c.bounds.steer_max = 2.0)),
        ("bounds.max_lateral_accel", Box::new(|c| c.bounds.max_lateral_accel = Some(-1.0))),
        ("safety.ellipse.semi_axis_x", Box::new(|c| c.safety.ellipse.semi_axis_x = 0.0)),
        ("safety.ellipse.semi_axis_y", Box::new(|c| c.safety.ellipse.semi_axis_y = -1.0)),
        ("safety.slack_penalty.linear", Box::new(|c| c.safety.slack_penalty.linear = -1.0)),
        ("state_slack_penalty.quadratic", Box::new(|c| c.state_slack_penalty.quadratic = 0.0)),
        ("safety.sqp_iterations", Box::new(|c| c.safety.sqp_iterations = 100)),
        (
            "safety.onset_hedge.window_s",
            Box::new(|c| c.safety.onset_hedge = controller::OnsetHedge::ConstantVelocityWithin { window_s: -1.0 }),
        ),
        (
            "safety.onset_hedge.window_s",
            Box::new(|c| c.safety.onset_hedge = controller::OnsetHedge::ConstantVelocityWithin { window_s: 1e9 }),
        ),
        ("safety.prediction_margin.lateral_m_per_s", Box::new(|c| c.safety.prediction_margin.lateral_m_per_s = -0.5)),
        (
            "safety.prediction_margin.longitudinal_m_per_s",
            Box::new(|c| c.safety.prediction_margin.longitudinal_m_per_s = f64::NAN),
        ),
        ("solver.tol_gap_rel", Box::new(|c| c.solver.tol_gap_rel = 0.0)),
        ("solver.max_iter", Box::new(|c| c.solver.max_iter = 0)),
    ];
    for (field, mutate) in cases {
        let mut config = MpcConfig::default();
        mutate(&mut config);
        let err = config.validate().unwrap_err();
        assert_eq!(err.field, field, "{err}");
        assert!(matches!(Mpc::new(config), Err(ControllerError::Config(_))));
    }
    MpcConfig::default().validate().unwrap();
    MpcConfig::comfort().validate().unwrap();
}

#[test]
fn config_json_uses_paper_defaults_and_rejects_unknown_fields() {
    let config: MpcConfig = serde_json::from_str(r#"{"horizon": 12, "weights": {"input": [1.0, 2.0]}}"#).unwrap();
    assert_eq!(config.horizon, 12);
    assert_eq!(config.weights.input, [1.0, 2.0]);
    assert_eq!(config.weights.state, [0.0, 0.1, 0.001, 1.0]);
    assert_eq!(config.bounds.steer_max, 0.52);
    assert_eq!(config.safety.ellipse.semi_axis_x, 7.0);
    let err = serde_json::from_str::<MpcConfig>(r#"{"horizn": 12}"#).unwrap_err();
    assert!(err.to_string().contains("horizn"), "{err}");
}

#[test]
fn the_dual_iteration_limit_reads_its_old_key_too() {
    let read = |json: &str| serde_json::from_str::<MpcConfig>(json).unwrap().solver.condensed.max_dual_iterations;
    assert_eq!(read(r#"{"solver": {"condensed": {"max_dual_iterations": 7}}}"#), 7);
    assert_eq!(read(r#"{"solver": {"condensed": {"max_active_set_solves": 9}}}"#), 9);
    let written = serde_json::to_string(&MpcConfig::default()).unwrap();
    assert!(written.contains("\"max_dual_iterations\":100") && !written.contains("max_active_set_solves"), "{written}");
}

/// A TV 9.5 m ahead, 0.3 m off the EV's line and 4 m/s slower: with the paper's radial projection the
/// half-planes lean sideways, so the planned states are driven sideways; the car-following points make
/// every in-path constraint the pure following distance `x_k <= c_x - a`.
fn slower_tv_just_off_the_line() -> Vec<[f64; 2]> {
    (1..=10).map(|k| [37.5 + 3.2 * k as f64, 7.875 + 0.3]).collect()
}

#[test]
fn car_following_points_sit_directly_behind_an_in_path_tv_and_leave_others_alone() {
    let e = SafetyEllipse::default();
    let tv = [30.0, 8.0];
    assert_eq!(e.car_following_point([25.0, 7.0], tv, true), [23.0, 8.0]);
    assert_eq!(e.car_following_point([25.0, 7.0], tv, false), [37.0, 8.0]);
    // At least b = 2.2 m to the side: the constant-speed point itself (radial projection keeps the side).
    assert_eq!(e.car_following_point([25.0, 10.3], tv, true), [25.0, 10.3]);
    let plane = e.tangent_half_plane(e.car_following_point([29.0, 8.5], tv, true), tv);
    assert!(plane.normal[1].abs() < 1e-15 && plane.normal[0] < 0.0, "{plane:?}");
    assert!((plane.offset / plane.normal[0] - (tv[0] - 7.0)).abs() < 1e-12, "x <= c_x - a: {plane:?}");
}

#[test]
fn defensive_preset_brakes_behind_a_slower_tv_where_the_paper_preset_steers() {
    let tv = slower_tv_just_off_the_line();
    let request = MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv);
    let defensive = Mpc::new(MpcConfig::defensive()).unwrap().solve(&request).unwrap();
    assert_eq!(defensive.status, MpcStatus::Solved);
    assert!(defensive.first_input().accel < -1.0, "{:?}", defensive.first_input());
    let lateral = |s: &controller::MpcSolution| s.states.iter().map(|x| (x.y - 7.875).abs()).fold(0.0, f64::max);
    assert!(lateral(&defensive) < 0.01, "defensive plan leaves its line by {} m", lateral(&defensive));
    for (k, (p, c)) in defensive.linearization_points.iter().zip(&tv).enumerate() {
        assert_eq!(*p, [c[0] - 7.0, c[1]], "step {}", k + 1);
    }
    let paper = Mpc::new(MpcConfig::paper()).unwrap().solve(&request).unwrap();
    assert!(lateral(&paper) > 0.1, "paper plan leaves its line by only {} m", lateral(&paper));
    // SQP refinements re-linearise at the plan by the same rule.
    let mut refined = MpcConfig::defensive();
    refined.safety.sqp_iterations = 2;
    let sol = Mpc::new(refined).unwrap().solve(&request).unwrap();
    assert_eq!(sol.linearization_points, defensive.linearization_points);
}

#[test]
fn car_following_keeps_a_faster_ev_behind_instead_of_overtaking() {
    // EV 22 m/s, TV 15 m/s in the EV's lane 10 m ahead: constant-speed points pass the TV after ~1.4 s.
    let ev = VehicleState::new(0.0, 7.875, 0.0, 22.0);
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [10.0 + 3.0 * k as f64, 7.875]).collect();
    let request = MpcRequest::new(ev, 7.875, 20.0).with_tv_positions(&tv);
    let last_tv_x = tv[9][0];
    // The paper's radial projection of those points lies on the ellipse's front: the plan brakes, then
    // accelerates at the 6 m/s^2 limit to end up ahead of the TV, i.e. through it.
    let paper = Mpc::new(MpcConfig::paper()).unwrap().solve(&request).unwrap();
    let end = paper.states[10];
    assert!(end.x > last_tv_x && end.v > 25.0 && paper.inputs[5].accel > 5.9, "paper plan ends at {end:?}");
    let mut config = MpcConfig::paper();
    config.safety.linearization = LinearizationMode::CarFollowing;
    let sol = Mpc::new(config).unwrap().solve(&request).unwrap();
    assert_eq!(sol.status, MpcStatus::Solved);
    assert!(sol.first_input().accel < -1.0, "{:?}", sol.first_input());
    assert!(sol.linearization_points.iter().zip(&tv).all(|(p, c)| p[0] < c[0]));
    assert!(sol.states[10].x < last_tv_x - 6.9, "car-following plan ends at {:?}", sol.states[10]);
}

#[test]
fn presets_by_name() {
    assert_eq!(MpcConfig::preset("paper").unwrap(), MpcConfig::default());
    assert_eq!(MpcConfig::preset("comfort").unwrap(), MpcConfig::comfort());
    let defensive = MpcConfig::preset("defensive").unwrap();
    assert_eq!(defensive.safety.linearization, LinearizationMode::CarFollowing);
    assert_eq!(defensive.weights, MpcConfig::comfort().weights);
    let err = MpcConfig::preset("aggressive").unwrap_err();
    assert_eq!(err.field, "preset");
    assert!(err.reason.contains("defensive"), "{}", err.reason);
}

/// Cost of eq. 2a plus input-rate terms of a plan, without any slack penalty (the paper's weights).
fn cost_without_slack_penalties(
    config: &MpcConfig,
    sol: &controller::MpcSolution,
    x0: f64,
    y_ref: f64,
    v_ref: f64,
) -> f64 {
    let w = &config.weights;
    let mut cost = 0.0;
    for (k, xi) in sol.states.iter().enumerate() {
        let q = if k == config.horizon { &w.terminal } else { &w.state };
        let x_ref = x0 + k as f64 * config.sampling_time_s() * v_ref;
        cost += q[0] * (xi.x - x_ref).powi(2)
            + q[1] * (xi.y - y_ref).powi(2)
            + q[2] * xi.psi.powi(2)
            + q[3] * (xi.v - v_ref).powi(2);
    }
    cost + sol.inputs.iter().map(|u| w.input[0] * u.accel.powi(2) + w.input[1] * u.steer.powi(2)).sum::<f64>()
}

#[test]
fn an_unavoidable_intrusion_has_a_positive_safety_slack_priced_in_the_objective() {
    // TV centre 3 m ahead of the EV in its lane for the whole horizon, moving with it: no plan stays
    // outside the ellipse, so the soft constraint's slack must be positive and paid for.
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [31.0 + 4.0 * k as f64, 7.875]).collect();
    for backend in [QpBackendKind::Condensed, QpBackendKind::Clarabel] {
        let config = MpcConfig { solver: SolverConfig { backend, ..SolverConfig::tight() }, ..MpcConfig::default() };
        let sol =
            Mpc::new(config.clone()).unwrap().solve(&MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv)).unwrap();
        assert_eq!(sol.status, MpcStatus::Solved, "{backend:?}");
        let largest = sol.safety_slacks.iter().copied().fold(0.0, f64::max);
        assert!(largest > 0.05, "{backend:?}: slacks {:?}", sol.safety_slacks);
        // Each slack is the plan's violation of its half-plane (ellipse-value units) ...
        let ellipse = config.safety.ellipse;
        for k in 1..=10 {
            let plane = ellipse.tangent_half_plane(sol.linearization_points[k - 1], tv[k - 1]);
            let violation = (-plane.margin(sol.states[k].position())).max(0.0);
            assert!((sol.safety_slacks[k - 1] - violation).abs() < 1e-9, "{backend:?} step {k}");
        }
        // ... and the objective is the plan's cost plus 1e4 s + 1e4 s^2 per slack.
        let p = config.safety.slack_penalty;
        let penalties: f64 = sol.safety_slacks.iter().map(|s| p.linear * s + p.quadratic * s * s).sum();
        let expected = cost_without_slack_penalties(&config, &sol, EV.x, 7.875, 20.0) + penalties;
        assert!((sol.objective - expected).abs() < 1e-9 * expected, "{backend:?}: {} vs {expected}", sol.objective);
    }
}

#[test]
fn a_reduced_accuracy_clarabel_solve_is_reported_as_almost_solved_and_used() {
    let tv = merging_tv();
    let request = MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv);
    let config = MpcConfig {
        solver: SolverConfig {
            backend: QpBackendKind::Clarabel,
            // Unreachable full tolerances: at the iteration limit only clarabel's reduced ones hold.
            tol_gap_abs: 1e-30,
            tol_gap_rel: 1e-30,
            tol_feas: 1e-30,
            max_iter: 20,
            ..SolverConfig::default()
        },
        ..MpcConfig::default()
    };
    let sol = Mpc::new(config).unwrap().solve(&request).unwrap();
    assert_eq!(sol.status, MpcStatus::AlmostSolved, "{}", sol.solver_status);
    assert_eq!(sol.solver_status, "AlmostSolved");
    let reference =
        Mpc::new(MpcConfig { solver: SolverConfig::tight(), ..MpcConfig::default() }).unwrap().solve(&request).unwrap();
    for (a, b) in sol.inputs.iter().zip(&reference.inputs) {
        assert!((a.accel - b.accel).abs() < 1e-3 && (a.steer - b.steer).abs() < 1e-3, "{a:?} vs {b:?}");
    }
}

/// The hedge of `safety.prediction_margin`: the ellipse grows along the horizon, so a TV driving straight
/// in the next lane 12 m ahead, which the paper's ellipse leaves alone, becomes a TV the EV slows for
/// once `b + growth * t_k` reaches its lane; the paper's behaviour is the zero margin.
#[test]
fn a_growing_prediction_margin_makes_the_ev_slow_for_a_tv_in_the_next_lane() {
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [40.0 + 3.6 * k as f64, 2.625]).collect();
    let request = MpcRequest::new(EV, 7.875, 20.0).with_tv_positions(&tv);
    let plain = Mpc::new(MpcConfig::defensive()).unwrap().solve(&request).unwrap();
    assert!(plain.first_input().accel.abs() < 1e-3, "{:?}", plain.first_input());
    assert_eq!(plain.linearization_points[9], [EV.x + 2.0 * 20.0, EV.y], "beside the TV: its own constant-speed point");

    let mut hedged = MpcConfig::defensive();
    hedged.safety.prediction_margin.lateral_m_per_s = 2.0;
    hedged.safety.prediction_margin.longitudinal_m_per_s = 1.0;
    let sol = Mpc::new(hedged.clone()).unwrap().solve(&request).unwrap();
    assert!(sol.first_input().accel < -0.5, "{:?}", sol.first_input());
    // b(t_k) = 2.2 + 2 t_k reaches the 5.25 m to the TV's lane after 1.525 s: steps 8..10 (t = 1.6..2 s)
    // are in the EV's path and linearised directly behind the TV, at a(t_k) = 7 + t_k.
    for (k, (p, c)) in sol.linearization_points.iter().zip(&tv).enumerate() {
        let t = 0.2 * (k + 1) as f64;
        if 2.2 + 2.0 * t >= 5.25 {
            assert_eq!(*p, [c[0] - (7.0 + t), c[1]], "step {}", k + 1);
        } else {
            assert_ne!(p[1], c[1], "step {} is beside the TV", k + 1);
        }
    }
    assert_eq!(hedged.safety.ellipse_at_step(10, 0.2), SafetyEllipse { semi_axis_x: 9.0, semi_axis_y: 6.2 });
}

/// With a second prediction the constraint uses the whole trajectory that comes nearer to the EV, either
/// way round, and a malformed one is refused by name.
#[test]
fn an_alternative_prediction_is_used_when_it_is_the_more_binding() {
    let far: Vec<[f64; 2]> = (1..=10).map(|k| [60.0 + 3.6 * k as f64, 2.625]).collect();
    let near = merging_tv();
    let solve = |request: MpcRequest<'_>| Mpc::new(MpcConfig::default()).unwrap().solve(&request).unwrap();
    let base = MpcRequest::new(EV, 7.875, 20.0);
    let with_near = solve(base.with_tv_positions(&near));
    for request in [
        base.with_tv_positions(&far).with_alternative_tv_positions(&near),
        base.with_tv_positions(&near).with_alternative_tv_positions(&far),
    ] {
        let hedged = solve(request);
        assert_eq!(hedged.inputs, with_near.inputs);
        assert_eq!(hedged.linearization_points, with_near.linearization_points);
    }
    assert!(solve(base.with_tv_positions(&far)).first_input().accel > with_near.first_input().accel + 1.0);
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    let err = mpc.solve(&base.with_tv_positions(&near).with_alternative_tv_positions(&near[..3])).unwrap_err();
    assert!(err.to_string().contains("alternative_tv_positions"), "{err}");
    let err = mpc.solve(&base.with_alternative_tv_positions(&near)).unwrap_err();
    assert!(err.to_string().contains("only used with tv_positions"), "{err}");
}

#[test]
fn the_onset_hedge_is_on_by_default_and_the_papers_constraint_is_named_none() {
    use controller::OnsetHedge;
    assert_eq!(MpcConfig::default().safety.onset_hedge, OnsetHedge::ConstantVelocityWithin { window_s: 1.0 });
    let none: MpcConfig = serde_json::from_str(r#"{"safety": {"onset_hedge": "none"}}"#).unwrap();
    assert_eq!((none.safety.onset_hedge, none.safety.onset_hedge.window_s()), (OnsetHedge::None, 0.0));
    let longer: MpcConfig =
        serde_json::from_str(r#"{"safety": {"onset_hedge": {"constant_velocity_within": {"window_s": 2.5}}}}"#)
            .unwrap();
    assert_eq!(longer.safety.onset_hedge.window_s(), 2.5);
    assert!(serde_json::from_str::<MpcConfig>(r#"{"safety": {"onset_hedge": "sometimes"}}"#).is_err());
}

#[test]
fn enum_names_are_their_serde_spelling() {
    for status in
        [MpcStatus::Solved, MpcStatus::AlmostSolved, MpcStatus::FallbackShiftedPlan, MpcStatus::FallbackBraking]
    {
        assert_eq!(serde_json::to_value(status).unwrap(), status.as_str());
    }
    for backend in [QpBackendKind::Condensed, QpBackendKind::Clarabel] {
        assert_eq!(serde_json::to_value(backend).unwrap(), backend.as_str());
    }
}

/// A closed-loop sequence of EV requests against the merging TV, the TV moving on by one step per call.
fn closed_loop_inputs(mpc: &mut Mpc, start: VehicleState, first_call: usize, calls: usize) -> Vec<[f64; 2]> {
    let mut state = start;
    let mut applied = Vec::new();
    for call in first_call..first_call + calls {
        let tv: Vec<[f64; 2]> = merging_tv().iter().map(|p| [p[0] + 3.6 * call as f64, p[1]]).collect();
        let sol = mpc.solve(&MpcRequest::new(state, 7.875, 20.0).with_tv_positions(&tv)).unwrap();
        applied.push([sol.first_input().accel, sol.first_input().steer]);
        state = sol.states[1];
    }
    applied
}

#[test]
fn a_state_read_as_json_continues_bit_for_bit_on_a_fresh_mpc_and_a_foreign_state_is_refused() {
    let mut original = Mpc::new(MpcConfig::default()).unwrap();
    let fresh_state = serde_json::to_string(&original.state()).unwrap();
    closed_loop_inputs(&mut original, EV, 0, 4);
    let state: controller::MpcState = serde_json::from_str(&serde_json::to_string(&original.state()).unwrap()).unwrap();
    let start = VehicleState::new(28.0 + 4.0 * 4.0, 7.6, 0.01, 19.0);
    let mut restored = Mpc::new(MpcConfig::default()).unwrap();
    restored.set_state(&state).unwrap();
    let expected = closed_loop_inputs(&mut original, start, 4, 6);
    assert_eq!(closed_loop_inputs(&mut restored, start, 4, 6), expected, "bit for bit");
    // Without the warm start (a fresh MPC's state) the same calls take other solver paths.
    let mut cold = Mpc::new(MpcConfig::default()).unwrap();
    cold.set_state(&serde_json::from_str(&fresh_state).unwrap()).unwrap();
    assert!(cold.state() != state);

    let mut other_horizon = Mpc::new(MpcConfig { horizon: 12, ..MpcConfig::default() }).unwrap();
    let before = other_horizon.state();
    let err = other_horizon.set_state(&state).unwrap_err();
    assert!(
        matches!(&err, controller::ControllerError::InvalidState { field, .. } if field == "previous_plan"),
        "a state, not a request: {err}"
    );
    assert_eq!(other_horizon.state(), before, "a refused state changes nothing");
}

#[test]
fn a_restored_plan_outside_the_input_bounds_is_refused_naming_its_field_and_one_from_the_maps_edge_restores() {
    let mut original = Mpc::new(MpcConfig::default()).unwrap();
    closed_loop_inputs(&mut original, EV, 0, 3);
    let good = serde_json::to_value(original.state()).unwrap();
    // Every number of the first input, or of the third state, set to `value`.
    let with = |part: &str, index: usize, value: f64| {
        let mut v = good.clone();
        let item = &mut v["previous_plan"][part][index];
        match item {
            serde_json::Value::Array(numbers) => numbers.iter_mut().for_each(|n| *n = value.into()),
            serde_json::Value::Object(fields) => fields.values_mut().for_each(|n| *n = value.into()),
            other => panic!("a plan's {part} entry is {other}"),
        }
        serde_json::from_value::<controller::MpcState>(v).unwrap()
    };
    let refused = |state: &controller::MpcState| {
        let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
        match mpc.set_state(state) {
            Err(controller::ControllerError::InvalidState { field, .. }) => field,
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(refused(&with("inputs", 0, 1e300)), "previous_plan.inputs");
    assert_eq!(refused(&with("inputs", 0, 0.6)), "previous_plan.inputs", "steering beyond steer_max 0.52");
    assert!(Mpc::new(MpcConfig::default()).unwrap().set_state(&with("inputs", 0, 0.5)).is_ok(), "within the bounds");
    // A plan solved from the edge of the map predicts beyond it, and its MPC's state restores.
    let mut at_the_edge = Mpc::new(MpcConfig::default()).unwrap();
    at_the_edge
        .solve(&MpcRequest::new(VehicleState::new(controller::MAX_POSITION_M, 7.875, 0.0, 30.0), 7.875, 30.0))
        .unwrap();
    let state = at_the_edge.state();
    assert!(Mpc::new(MpcConfig::default()).unwrap().set_state(&state).is_ok());
}
