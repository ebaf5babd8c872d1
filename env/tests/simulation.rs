//! The simulation's contract: step API, errors that change nothing, determinism, drivers, batching.

use controller::MpcConfig;
use env::{
    rollout, ControlInput, DriverKind, DrivingTask, EnvError, Road, Role, Scenario, SimConfig, Simulation, Trajectory,
    VehicleState,
};

fn sim(ev: DriverKind, tv: DriverKind) -> Simulation {
    Simulation::with_drivers(SimConfig::default(), ev, tv).unwrap()
}

/// Both vehicles keep the lane they start in, at their initial speed.
fn straight_scenario(ev: VehicleState, tv: VehicleState) -> Scenario {
    let road = Road::default();
    Scenario {
        ev_start: ev,
        tv_start: tv,
        ev_task: DrivingTask::keep_lane(road.lane_of(ev.y), ev.v),
        tv_task: DrivingTask::keep_lane(road.lane_of(tv.y), tv.v),
    }
}

#[test]
fn step_before_reset_is_an_error() {
    let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
    assert!(matches!(s.step(None, None), Err(EnvError::State(_))));
}

#[test]
fn full_braking_stops_a_vehicle_and_never_drives_it_backwards() {
    let mut s = sim(DriverKind::External, DriverKind::ConstantSpeed);
    s.reset(Some(3)).unwrap();
    let v0 = s.state(Role::Ev).v;
    // The model's v' = a alone would reach -v0 after twice the stopping time.
    let stopping_steps = (v0 / 9.0 / s.config().control_period_s).ceil() as usize;
    let mut stopped_at = None;
    for _ in 0..2 * stopping_steps + 2 {
        s.step(Some(ControlInput::new(-9.0, 0.0)), None).unwrap();
        let ev = s.state(Role::Ev);
        assert!(ev.v >= 0.0, "{ev:?}");
        if ev.v == 0.0 {
            let x = *stopped_at.get_or_insert(ev.x);
            assert_eq!(ev.x, x, "a stopped vehicle stays where it stopped");
        }
    }
    assert!(stopped_at.is_some());
}

#[test]
fn non_finite_action_is_rejected_and_changes_nothing() {
    let mut s = sim(DriverKind::External, DriverKind::Mpc);
    s.reset(Some(3)).unwrap();
    let before = (s.state(Role::Ev), s.state(Role::Tv), s.time_s(), s.history(Role::Tv).to_vec());
    let err = s.step(Some(ControlInput::new(f64::NAN, 0.0)), None).unwrap_err();
    assert!(matches!(&err, EnvError::InvalidAction { vehicle, .. } if vehicle == "ev"), "{err}");
    assert_eq!(before, (s.state(Role::Ev), s.state(Role::Tv), s.time_s(), s.history(Role::Tv).to_vec()));
    // An external vehicle needs an action.
    let err = s.step(None, None).unwrap_err();
    assert!(err.to_string().contains("input is required"), "{err}");
    s.step(Some(ControlInput::ZERO), None).unwrap();
}

/// A user's driver with a bug: it answers `input`.
#[derive(Clone)]
struct Answering(ControlInput);

impl env::Driver for Answering {
    fn name(&self) -> &str {
        "answering"
    }

    fn reset(&mut self, _: &DrivingTask, _: &Road) {}

    fn act(&mut self, _: &env::DriverContext<'_>) -> Result<env::DriverDecision, EnvError> {
        Ok(env::DriverDecision::input(self.0))
    }

    fn clone_box(&self) -> Box<dyn env::Driver> {
        Box::new(self.clone())
    }
}

/// A driver of one's own with memory: it accelerates by its count of control periods so far.
#[derive(Clone)]
struct Counting(u32);

impl env::Driver for Counting {
    fn name(&self) -> &str {
        "counting"
    }

    fn reset(&mut self, _: &DrivingTask, _: &Road) {
        self.0 = 0;
    }

    fn act(&mut self, _: &env::DriverContext<'_>) -> Result<env::DriverDecision, EnvError> {
        self.0 += 1;
        Ok(env::DriverDecision::input(ControlInput::new(0.1 * f64::from(self.0), 0.0)))
    }

    fn clone_box(&self) -> Box<dyn env::Driver> {
        Box::new(self.clone())
    }

    fn state(&self) -> env::DriverState {
        env::DriverState::Custom(self.0.to_le_bytes().to_vec())
    }

    fn set_state(&mut self, state: &env::DriverState) -> Result<(), EnvError> {
        match state {
            env::DriverState::Custom(bytes) if bytes.len() == 4 => {
                self.0 = u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
                Ok(())
            }
            other => Err(EnvError::driver("counting", format!("cannot take the state {other:?}"))),
        }
    }
}

#[test]
fn a_custom_drivers_memory_travels_in_a_snapshot_as_its_own_encoding() {
    let build = || {
        let config = SimConfig::default();
        let tv = DriverKind::ConstantSpeed.build(&config, Role::Tv).unwrap();
        Simulation::new(config, Some(Box::new(Counting(0))), tv).unwrap()
    };
    let mut original = build();
    original.reset(Some(5)).unwrap();
    for _ in 0..7 {
        original.step(None, None).unwrap();
    }
    let json = serde_json::to_string(&original.snapshot()).unwrap();
    let mut restored = build();
    restored.restore(&serde_json::from_str(&json).unwrap()).unwrap();
    for _ in 0..5 {
        assert_eq!(original.step(None, None).unwrap(), restored.step(None, None).unwrap());
    }
}

/// A driver that counts the episodes it was started on.
#[derive(Clone)]
struct Starts(std::sync::Arc<std::sync::atomic::AtomicUsize>);

impl env::Driver for Starts {
    fn name(&self) -> &str {
        "starts"
    }

    fn reset(&mut self, _: &DrivingTask, _: &Road) {}

    fn start_episode(&mut self) -> Result<(), EnvError> {
        self.0.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Ok(())
    }

    fn act(&mut self, _: &env::DriverContext<'_>) -> Result<env::DriverDecision, EnvError> {
        Ok(env::DriverDecision::input(ControlInput::ZERO))
    }

    fn clone_box(&self) -> Box<dyn env::Driver> {
        Box::new(self.clone())
    }
}

#[test]
fn a_driver_set_mid_episode_starts_that_episode_and_a_pairing_new_refuses_is_refused() {
    let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
    s.reset(Some(4)).unwrap();
    s.step(None, None).unwrap();
    let starts = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    s.set_driver(Role::Ev, Some(Box::new(Starts(starts.clone())))).unwrap();
    assert_eq!(starts.load(std::sync::atomic::Ordering::SeqCst), 1);
    s.step(None, None).unwrap();
    s.set_driver(Role::Tv, None).unwrap();
    let oracle = DriverKind::OracleMpc.build(s.config(), Role::Ev).unwrap();
    assert!(matches!(s.set_driver(Role::Ev, oracle), Err(EnvError::Config { field, .. }) if field == "ev_driver"));
    assert_eq!(s.driver_name(Role::Ev), "starts", "the refused driver changed nothing");
}

#[test]
fn an_mpc_driver_planning_at_another_sampling_time_is_refused() {
    let config = SimConfig::default();
    let mut mpc = config.mpc(Role::Ev);
    mpc.dt = Some(0.1);
    let ev = env::MpcDriver::with_predictor(mpc, Box::new(predictor::ConstantVelocity)).unwrap();
    let tv = DriverKind::Mpc.build(&config, Role::Tv).unwrap();
    match Simulation::new(config.clone(), Some(Box::new(ev)), tv) {
        Err(EnvError::Config { field, reason }) => {
            assert_eq!(field, "ev_driver");
            assert!(reason.contains("plans 0.1 s steps"), "{reason}");
        }
        other => panic!("accepted or wrong error: {:?}", other.err()),
    }
    let built = env::MpcDriver::with_predictor(config.mpc(Role::Ev), Box::new(predictor::ConstantVelocity)).unwrap();
    assert!(Simulation::new(config.clone(), Some(Box::new(built)), DriverKind::Mpc.build(&config, Role::Tv).unwrap())
        .is_ok());
}

#[test]
fn a_refused_snapshot_leaves_no_episode_under_way() {
    let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
    s.reset(Some(2)).unwrap();
    s.step(None, None).unwrap();
    let mut snapshot = s.snapshot();
    snapshot.tv.history.truncate(3);
    let mut other = sim(DriverKind::CvMpc, DriverKind::Mpc);
    other.reset(Some(9)).unwrap();
    assert!(other.restore(&snapshot).is_err());
    assert!(matches!(other.step(None, None), Err(EnvError::State(_))), "a half-restored episode does not run");
}

/// Two drivers that keep the same kind of state (every MPC driver's is its MPC's) are still told apart: a
/// CV-MPC's snapshot would otherwise restore into a GRU-MPC and continue as another run.
#[test]
fn a_snapshot_restores_only_into_a_simulation_with_the_same_drivers() {
    let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
    s.reset(Some(2)).unwrap();
    s.step(None, None).unwrap();
    let snapshot = s.snapshot();
    assert_eq!((snapshot.ev.driver_name.as_str(), snapshot.tv.driver_name.as_str()), ("cv_mpc", "mpc"));
    let mut other = sim(DriverKind::GruMpc, DriverKind::Mpc);
    let message = other.restore(&snapshot).unwrap_err().to_string();
    assert!(
        message.contains("state.ev.driver_name") && message.contains("`cv_mpc`") && message.contains("`gru_mpc`"),
        "{message}"
    );
    let mut external =
        Simulation::new(SimConfig::default(), DriverKind::CvMpc.build(&SimConfig::default(), Role::Ev).unwrap(), None)
            .unwrap();
    let message = external.restore(&snapshot).unwrap_err().to_string();
    assert!(message.contains("state.tv.driver_name") && message.contains("`external`"), "{message}");
    sim(DriverKind::CvMpc, DriverKind::Mpc).restore(&snapshot).unwrap();
}

#[test]
fn a_driver_answering_a_non_finite_input_is_an_error_naming_it_and_moves_nothing() {
    for input in [ControlInput::new(f64::NAN, 0.0), ControlInput::new(0.0, f64::INFINITY)] {
        let config = SimConfig::default();
        let tv = DriverKind::ConstantSpeed.build(&config, Role::Tv).unwrap();
        let mut s = Simulation::new(config, Some(Box::new(Answering(input))), tv).unwrap();
        s.reset_to(Scenario::paper()).unwrap();
        let (ev, tv) = (s.state(Role::Ev), s.state(Role::Tv));
        match s.step(None, None) {
            Err(EnvError::Driver { vehicle, reason, .. }) => {
                assert_eq!(vehicle, "answering");
                assert!(reason.contains("non-finite input"), "{reason}");
            }
            other => panic!("expected a driver error, got {other:?}"),
        }
        assert_eq!((s.state(Role::Ev), s.state(Role::Tv), s.steps_taken()), (ev, tv, 0));
    }
}

#[test]
fn external_inputs_are_clipped_to_the_input_bounds() {
    let mut s = sim(DriverKind::External, DriverKind::External);
    s.reset(Some(0)).unwrap();
    let r = s.step(Some(ControlInput::new(100.0, -3.0)), Some(ControlInput::new(-100.0, 0.1))).unwrap();
    assert_eq!(r.ev_input, ControlInput::new(6.0, -0.52));
    assert_eq!(r.tv_input, ControlInput::new(-9.0, 0.1));
}

#[test]
fn same_seed_gives_the_same_episode_and_different_seeds_differ() {
    let run = |seed| {
        let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
        s.reset(Some(seed)).unwrap();
        serde_json::to_string(&rollout(&mut s, 20).unwrap()).unwrap()
    };
    assert_eq!(run(42), run(42));
    assert_ne!(run(42), run(43));
}

#[test]
fn two_runs_of_an_episode_have_equal_trajectories_whatever_their_solve_times() {
    let mut s = sim(DriverKind::GruMpc, DriverKind::Mpc);
    let mut run = |seed| {
        s.reset(Some(seed)).unwrap();
        rollout(&mut s, 20).unwrap()
    };
    let (first, mut second) = (run(42), run(42));
    // Wall-clock times differ between runs; made to differ here whatever the clock measured.
    for stats in second.ev_mpc.iter_mut().flatten() {
        stats.solve_time_us += 1.0;
    }
    assert_eq!(first, second);
    assert_ne!(first, run(43));
}

#[test]
fn an_episode_does_not_depend_on_the_episodes_before_it() {
    let run = |sim: &mut Simulation, seed| {
        sim.reset(Some(seed)).unwrap();
        serde_json::to_string(&rollout(sim, 30).unwrap()).unwrap()
    };
    let mut reused = sim(DriverKind::GruMpc, DriverKind::Mpc);
    for seed in [3, 4, 5] {
        run(&mut reused, seed);
    }
    let after_others = run(&mut reused, 9);
    assert_eq!(after_others, run(&mut sim(DriverKind::GruMpc, DriverKind::Mpc), 9));
}

#[test]
fn reset_without_seed_continues_the_random_stream() {
    let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
    let a = s.reset(Some(5)).unwrap().clone();
    let b = s.reset(None).unwrap().clone();
    assert_ne!(a, b);
    let a2 = s.reset(Some(5)).unwrap().clone();
    assert_eq!(a, a2);
}

#[test]
fn randomised_scenarios_put_the_tv_in_an_adjacent_lane_within_the_ranges() {
    // Planned cut-ins, before the gap acceptance (tests/scenario.rs) drops some.
    let mut config = SimConfig::default();
    config.scenario.gap_acceptance = None;
    let mut s = Simulation::with_drivers(config.clone(), DriverKind::CvMpc, DriverKind::Mpc).unwrap();
    let mut merges = 0;
    for seed in 0..200 {
        let sc = s.reset(Some(seed)).unwrap().clone();
        assert_eq!(sc.ev_task.lane, sc.ev_task.target_lane);
        assert_eq!((sc.ev_task.lane as i64 - sc.tv_task.lane as i64).abs(), 1);
        assert!(sc.tv_task.target_lane == sc.ev_task.lane || sc.tv_task.target_lane == sc.tv_task.lane);
        merges += (sc.tv_task.target_lane == sc.ev_task.lane) as usize;
        let gap = sc.tv_start.x - sc.ev_start.x;
        assert!(gap >= config.scenario.gap[0] && gap <= config.scenario.gap[1]);
        assert!(sc.ev_start.v >= config.scenario.ev_speed[0] && sc.ev_start.v <= config.scenario.ev_speed[1]);
        assert_eq!(sc.ev_start.y, config.road.lane_center(sc.ev_task.lane));
    }
    // merge_probability 0.8: 160 expected; a binomial 3-sigma band is +-17.
    assert!((140..=180).contains(&merges), "{merges} merges out of 200");
}

#[test]
fn histories_hold_positions_a_tenth_of_a_second_apart() {
    let mut s = sim(DriverKind::ConstantSpeed, DriverKind::ConstantSpeed);
    s.reset_to(straight_scenario(VehicleState::new(0.0, 7.875, 0.0, 20.0), VehicleState::new(50.0, 7.875, 0.0, 10.0)))
        .unwrap();
    assert_eq!(s.history(Role::Tv).len(), 30);
    assert_eq!(*s.history(Role::Tv).last().unwrap(), [50.0, 7.875]);
    assert!((s.history(Role::Tv)[0][0] - (50.0 - 29.0 * 0.1 * 10.0)).abs() < 1e-9);
    s.step(None, None).unwrap();
    let h = s.history(Role::Tv);
    assert_eq!(h.len(), 30);
    assert!((h[29][0] - 52.0).abs() < 1e-9 && (h[28][0] - 51.0).abs() < 1e-9 && (h[27][0] - 50.0).abs() < 1e-9);
}

#[test]
fn rear_end_collision_terminates_the_episode() {
    let mut s = sim(DriverKind::External, DriverKind::ConstantSpeed);
    s.reset_to(straight_scenario(VehicleState::new(0.0, 7.875, 0.0, 20.0), VehicleState::new(12.0, 7.875, 0.0, 0.0)))
        .unwrap();
    let mut last = None;
    for _ in 0..10 {
        let r = s.step(Some(ControlInput::ZERO), None).unwrap();
        let done = r.terminated;
        last = Some(r);
        if done {
            break;
        }
    }
    let r = last.unwrap();
    assert!(r.collision && r.terminated && r.distance_m == 0.0);
    // Gap of 7 m between bumpers closes at 20 m/s: the overlap starts in the second control period.
    assert_eq!(r.step, 2);
    assert!(matches!(s.step(Some(ControlInput::ZERO), None), Err(EnvError::State(_))));
}

#[test]
fn steering_off_the_road_terminates_the_episode() {
    let mut s = sim(DriverKind::External, DriverKind::ConstantSpeed);
    s.reset_to(straight_scenario(VehicleState::new(0.0, 2.625, 0.0, 20.0), VehicleState::new(100.0, 7.875, 0.0, 20.0)))
        .unwrap();
    let mut off = false;
    for _ in 0..20 {
        let r = s.step(Some(ControlInput::new(0.0, -0.52)), None).unwrap();
        if r.terminated {
            off = r.ev_off_road && !r.collision;
            break;
        }
    }
    assert!(off);
}

#[test]
fn a_vehicle_turning_full_circles_keeps_its_heading_in_minus_pi_to_pi() {
    let mut s = sim(DriverKind::External, DriverKind::ConstantSpeed);
    s.reset_to(straight_scenario(VehicleState::new(0.0, 2.625, 0.0, 8.0), VehicleState::new(100.0, 13.125, 0.0, 8.0)))
        .unwrap();
    let mut turned = 0.0;
    let mut previous = 0.0;
    for _ in 0..40 {
        let r = s.step(Some(ControlInput::new(0.0, 0.52)), None).unwrap();
        assert!(!r.terminated, "the circle stays on the road, clear of the TV");
        let psi = r.ev_state.psi;
        assert!(-std::f64::consts::PI < psi && psi <= std::f64::consts::PI, "{psi}");
        // Each period turns less than half a circle, so the wrapped difference is the turn.
        let mut change = psi - previous;
        if change < -std::f64::consts::PI {
            change += std::f64::consts::TAU;
        }
        assert!(change > 0.0, "a left turn turns left: {change}");
        turned += change;
        previous = psi;
    }
    assert!(turned > std::f64::consts::TAU, "more than a full circle: {turned} rad");
}

#[test]
fn constant_speed_driver_keeps_speed_and_lane() {
    let mut s = sim(DriverKind::ConstantSpeed, DriverKind::ConstantSpeed);
    s.reset_to(straight_scenario(VehicleState::new(0.0, 8.5, 0.05, 20.0), VehicleState::new(100.0, 7.875, 0.0, 15.0)))
        .unwrap();
    let t = rollout(&mut s, 50).unwrap();
    let ev = t.ev_states.last().unwrap();
    assert!((ev.v - 20.0).abs() < 1e-9);
    assert!((ev.y - 7.875).abs() < 0.1 && ev.psi.abs() < 0.01, "{ev:?}");
}

#[test]
fn scripted_driver_follows_the_papers_lane_change_path() {
    let mut s = sim(DriverKind::ConstantSpeed, DriverKind::Scripted);
    let scenario = Scenario {
        tv_task: DrivingTask {
            lane: 0,
            target_lane: 1,
            lane_change_start_s: 1.0,
            lane_change_duration_s: 4.0,
            reference_speed: 20.0,
        },
        ..straight_scenario(VehicleState::new(0.0, 13.125, 0.0, 20.0), VehicleState::new(0.0, 2.625, 0.0, 20.0))
    };
    s.reset_to(scenario).unwrap();
    let t = rollout(&mut s, 40).unwrap();
    assert_eq!(t.len(), 40);
    // Stage I: straight until t = 1 s (5 steps); stage II: the cubic from x0 = 20 to xT = 100.
    for k in 0..=5 {
        assert!((t.tv_states[k].y - 2.625).abs() < 1e-9);
    }
    let mut worst: f64 = 0.0;
    for st in &t.tv_states[5..] {
        let expected = predictor::dataset::lane_change_lateral(2.625, 7.875, 20.0, 100.0, st.x);
        worst = worst.max((st.y - expected).abs());
    }
    assert!(worst < 0.35, "tracking error {worst} m");
    let end = t.tv_states.last().unwrap();
    assert!((end.y - 7.875).abs() < 0.05 && (end.v - 20.0).abs() < 1e-9, "{end:?}");
}

/// Also at twice the paper's control period, set in one place: the MPC's unset sampling time follows it.
/// The paper's weights are tuned for its 0.2 s; over longer holds its steering swings between the bounds
/// (the Euler model of eq. 1 misjudges a 0.4 s turn), so the longer period drives the comfort preset.
#[test]
fn tv_mpc_changes_lane_and_tracks_reference_speed() {
    for (control_period_s, tv_mpc) in [(0.2, MpcConfig::paper()), (0.4, MpcConfig::comfort())] {
        let config = SimConfig { control_period_s, tv_mpc, ..SimConfig::default() };
        assert_eq!(config.mpc(Role::Tv).sampling_time_s(), control_period_s);
        let mut s = Simulation::with_drivers(config, DriverKind::ConstantSpeed, DriverKind::Mpc).unwrap();
        // The EV drives in the top lane, out of the way of the TV's change from the bottom to the middle lane.
        let mut scenario = Scenario::paper();
        scenario.ev_start.y = 13.125;
        scenario.ev_task = DrivingTask::keep_lane(2, 20.0);
        s.reset_to(scenario).unwrap();
        let steps = (10.0 / control_period_s).round() as usize;
        let t = rollout(&mut s, steps).unwrap();
        assert_eq!((t.len(), t.dt), (steps, control_period_s));
        let tv = t.tv_states.last().unwrap();
        assert!((tv.y - 7.875).abs() < 0.05 && (tv.v - 20.0).abs() < 0.3, "T = {control_period_s}: {tv:?}");
        assert!(t.tv_mpc.iter().all(|m| m.is_some()));
    }
}

/// The oracle predicts the TV's true future bit for bit: each step's prediction is the positions the TV
/// then drives through, and a simulation restored from a snapshot at that step (which keeps no look-ahead
/// from the step before and runs one anew) takes the same step, for the TV-MPC whose look-ahead is
/// reused and for the reactive TV whose look-ahead is not.
#[test]
fn the_oracles_prediction_is_the_tvs_true_future_and_equals_a_fresh_look_ahead() {
    for (tv, seeds) in [(DriverKind::Mpc, 0..12), (DriverKind::ReactiveMpc, 0..4)] {
        for seed in seeds {
            let mut s = sim(DriverKind::OracleMpc, tv);
            s.reset(Some(seed)).unwrap();
            let (mut predictions, mut tv_positions) = (Vec::new(), Vec::new());
            for k in 0..40 {
                let mut fresh = sim(DriverKind::OracleMpc, tv);
                fresh.restore(&s.snapshot()).unwrap();
                let (a, b) = (s.step(None, None).unwrap(), fresh.step(None, None).unwrap());
                assert_eq!(a.ev_prediction_of_tv, b.ev_prediction_of_tv, "{tv:?} seed {seed} step {k}");
                assert_eq!((a.ev_input, a.tv_state), (b.ev_input, b.tv_state), "{tv:?} seed {seed} step {k}");
                predictions.push(a.ev_prediction_of_tv.unwrap());
                tv_positions.push(a.tv_state.position());
                if a.terminated {
                    break;
                }
            }
            if tv == DriverKind::Mpc {
                for (k, predicted) in predictions.iter().enumerate().filter(|(k, p)| k + p.len() <= tv_positions.len())
                {
                    assert_eq!(predicted[..], tv_positions[k..k + predicted.len()], "seed {seed} step {k}");
                }
            }
        }
    }
}

/// A TV driver that reads only its own vehicle and remembers how often it acted (its acceleration grows
/// with each act), so that a copy of it that acted more often drives on differently.
#[derive(Clone)]
struct CountingDriver {
    acts: u32,
}

impl env::Driver for CountingDriver {
    fn name(&self) -> &str {
        "counting"
    }

    fn reset(&mut self, _task: &DrivingTask, _road: &Road) {
        self.acts = 0;
    }

    fn act(&mut self, _ctx: &env::DriverContext<'_>) -> Result<env::DriverDecision, EnvError> {
        self.acts += 1;
        Ok(env::DriverDecision::input(ControlInput::new(0.1 * f64::from(self.acts), 0.0)))
    }

    fn reads_only_own_vehicle(&self) -> bool {
        true
    }

    fn clone_box(&self) -> Box<dyn env::Driver> {
        Box::new(self.clone())
    }
}

/// A look-ahead kept from the step before is reused only when the TV's own driver drove that period: a
/// TV given its driver's very inputs from outside (its driver then never acts) gets the oracle's
/// prediction of its driver as it is, as a look-ahead made anew (`consult`) gives it, and so does a
/// simulation cloned mid-episode.
#[test]
fn a_kept_look_ahead_is_reused_only_after_the_tvs_own_driver_drove() {
    let config = SimConfig::default();
    let counting = |config: &SimConfig| {
        let ev = DriverKind::OracleMpc.build(config, Role::Ev).unwrap();
        Simulation::new(config.clone(), ev, Some(Box::new(CountingDriver { acts: 0 }))).unwrap()
    };
    let mut original = counting(&config);
    original.reset(Some(3)).unwrap();
    let tv_inputs: Vec<_> = (0..12).map(|_| original.step(None, None).unwrap().tv_input).collect();
    let mut replay = counting(&config);
    replay.reset(Some(3)).unwrap();
    let mut anew = DriverKind::OracleMpc.build(&config, Role::Ev).unwrap().unwrap();
    anew.reset(&replay.scenario().unwrap().ev_task, &config.road);
    for (k, &u) in tv_inputs.iter().enumerate() {
        let expected = replay.consult(Role::Ev, anew.as_mut()).unwrap().predicted_other;
        let mut clone = replay.clone();
        for s in [&mut replay, &mut clone] {
            assert_eq!(s.step(None, Some(u)).unwrap().ev_prediction_of_tv, expected, "step {k}");
        }
    }
}

#[test]
fn two_drivers_that_read_each_others_true_future_are_refused_when_built() {
    let err =
        Simulation::with_drivers(SimConfig::default(), DriverKind::OracleMpc, DriverKind::OracleMpc).err().unwrap();
    assert!(
        matches!(&err, EnvError::Config { field, reason } if field == "tv_driver" && reason.contains("cannot face each other")),
        "{err}"
    );
}

#[test]
fn an_oracle_facing_an_external_vehicle_is_refused_when_the_simulation_is_built() {
    for (ev, tv, field) in [
        (DriverKind::OracleMpc, DriverKind::External, "ev_driver"),
        (DriverKind::External, DriverKind::OracleMpc, "tv_driver"),
    ] {
        match Simulation::with_drivers(SimConfig::default(), ev, tv) {
            Err(EnvError::Config { field: f, reason }) => {
                assert_eq!(f, field);
                assert!(reason.contains("true future"), "{reason}");
            }
            other => panic!("accepted or wrong error: {:?}", other.err()),
        }
    }
}

#[test]
fn parallel_evaluation_episodes_equal_sequential_rollouts() {
    let seeds: Vec<u64> = (10..16).collect();
    let (ev, tv) = (DriverKind::CvMpc.into(), DriverKind::Mpc.into());
    let parallel = env::evaluation::Evaluation {
        config: &SimConfig::default(),
        ev: &ev,
        tv: &tv,
        registry: &env::DriverRegistry::new(),
        seeds: &seeds,
        steps: 30,
        include_paper: false,
    }
    .run(|| {})
    .unwrap();
    for (seed, p) in seeds.iter().zip(&parallel) {
        let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
        s.reset(Some(*seed)).unwrap();
        let sequential = env::evaluation::EpisodeMetrics::from_trajectory(&rollout(&mut s, 30).unwrap());
        // Wall-clock solve times differ; everything serialised must not.
        let (a, b) = (serde_json::to_value(&sequential).unwrap(), serde_json::to_value(p).unwrap());
        let without_times = |mut v: serde_json::Value| {
            v.as_object_mut().unwrap().retain(|k, _| !k.contains("solve_time"));
            v
        };
        assert_eq!(without_times(a), without_times(b), "seed {seed}");
    }
}

#[test]
fn trajectory_json_round_trips() {
    let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
    s.reset_to(Scenario::paper()).unwrap();
    let t = rollout(&mut s, 11).unwrap();
    let json = serde_json::to_value(&t).unwrap();
    for key in ["dt", "ev_states", "tv_states", "ev_inputs", "tv_predictions", "collision", "min_ellipse_value"] {
        assert!(json.get(key).is_some(), "missing {key}");
    }
    assert_eq!(json["ev_states"][0], serde_json::json!([28.0, 7.875, 0.0, 20.0]));
    let back: Trajectory = serde_json::from_value(json).unwrap();
    assert_eq!(back.ev_states, t.ev_states);
    assert_eq!(back.tv_predictions, t.tv_predictions);
}

/// A named change that makes a config invalid.
type BadField = (&'static str, Box<dyn Fn(&mut SimConfig)>);

#[test]
fn invalid_configs_name_the_field() {
    let cases: Vec<BadField> = vec![
        ("control_period_s", Box::new(|c| c.control_period_s = 0.25)),
        // Beyond the controller's longest sampling time, which the MPCs' unset `dt` would follow.
        ("control_period_s", Box::new(|c| c.control_period_s = 6.0)),
        ("integration_step_s", Box::new(|c| c.integration_step_s = f64::NAN)),
        // ~1e299 RK4 substeps per step would never return: the work of a step is bounded.
        ("integration_step_s", Box::new(|c| c.integration_step_s = 1e-300)),
        ("integration_step_s", Box::new(|c| c.integration_step_s = 0.2 / 20_000.0)),
        ("history_dt_s", Box::new(|c| c.history_dt_s = 0.07)),
        ("history_len", Box::new(|c| c.history_len = 1)),
        ("road.lane_count", Box::new(|c| c.road.lane_count = 0)),
        ("road.lane_width", Box::new(|c| c.road.lane_width = -5.0)),
        // Absurd but finite values would saturate every observation: rejected with the field named.
        ("road.lane_width", Box::new(|c| c.road.lane_width = 1e12)),
        // A vehicle that does not fit in its lane: named by the road, not by the MPC bounds it breaks.
        ("road.lane_width", Box::new(|c| c.road.lane_width = 0.5)),
        ("footprint.width", Box::new(|c| c.footprint.width = 1e6)),
        ("scenario.ev_speed", Box::new(|c| c.scenario.ev_speed = [1e9, 1e9])),
        ("scenario.tv_reference_speed", Box::new(|c| c.scenario.tv_reference_speed = [20.0, 1000.0])),
        ("ev_mpc.bounds.v_max", Box::new(|c| c.ev_mpc.bounds.v_max = 1e6)),
        ("tv_mpc.weights.state[3]", Box::new(|c| c.tv_mpc.weights.state[3] = 1e300)),
        ("ev_mpc.safety.slack_penalty.quadratic", Box::new(|c| c.ev_mpc.safety.slack_penalty.quadratic = 1e20)),
        ("footprint.length", Box::new(|c| c.footprint.length = 0.0)),
        ("vehicle.l_rear", Box::new(|c| c.vehicle.l_rear = 0.0)),
        ("ev_mpc.horizon", Box::new(|c| c.ev_mpc.horizon = 0)),
        ("tv_mpc.weights.input[1]", Box::new(|c| c.tv_mpc.weights.input[1] = -1.0)),
        ("ev_mpc.bounds.y_max", Box::new(|c| c.ev_mpc.bounds.y_max = Some(30.0))),
        ("tv_mpc.dt", Box::new(|c| c.tv_mpc.dt = Some(0.1))),
        (
            "ev_mpc.dt",
            Box::new(|c| {
                c.control_period_s = 0.4;
                c.ev_mpc.dt = Some(0.2);
            }),
        ),
        ("scenario.gap", Box::new(|c| c.scenario.gap = [10.0, 5.0])),
        ("scenario.merge_probability", Box::new(|c| c.scenario.merge_probability = 1.5)),
        (
            "scenario.gap_acceptance.min_gap_m",
            Box::new(|c| {
                c.scenario.gap_acceptance = Some(env::GapAcceptance { min_gap_m: -1.0, ..Default::default() })
            }),
        ),
        (
            "scenario.gap_acceptance.max_imposed_braking_m_s2",
            Box::new(|c| {
                c.scenario.gap_acceptance =
                    Some(env::GapAcceptance { max_imposed_braking_m_s2: 0.0, ..Default::default() })
            }),
        ),
    ];
    for (field, mutate) in cases {
        let mut config = SimConfig::default();
        mutate(&mut config);
        match Simulation::with_drivers(config, DriverKind::CvMpc, DriverKind::Mpc) {
            Err(EnvError::Config { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("{field}: unexpected error {e}"),
            Ok(_) => panic!("{field}: accepted"),
        }
    }
    let err = serde_json::from_str::<SimConfig>(r#"{"road": {"lanes": 3}}"#).unwrap_err();
    assert!(err.to_string().contains("lanes"));
    assert!("gru_mpc2".parse::<DriverKind>().unwrap_err().to_string().contains("cv_mpc"));
}

#[test]
fn invalid_scenarios_are_rejected() {
    let mut s = sim(DriverKind::CvMpc, DriverKind::Mpc);
    let mut sc = Scenario::paper();
    sc.tv_task.target_lane = 3;
    assert!(matches!(s.reset_to(sc), Err(EnvError::Config { .. })));
    let mut sc = Scenario::paper();
    sc.ev_start.v = f64::INFINITY;
    assert!(s.reset_to(sc).is_err());
    for unreachable in [
        VehicleState::new(0.0, 2.625, 0.0, -1.0),
        VehicleState::new(0.0, 2.625, 3.5, 20.0),
        VehicleState::new(2e9, 2.625, 0.0, 20.0),
    ] {
        let sc = Scenario { tv_start: unreachable, ..Scenario::paper() };
        let error = s.reset_to(sc).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(error.contains("scenario.tv_start"), "{error}");
    }
}

#[test]
fn recorded_tv_trajectories_start_with_the_pre_episode_history_and_mark_the_first_turning_point() {
    let config = SimConfig::default();
    let recorded = env::record_tv_trajectories(&config, &config.tv_mpc, 20, 30, 500).unwrap();
    assert_eq!(recorded.len(), 20);
    // Every planned lane change is recorded: the gap acceptance plays no part, though it changes some of
    // these seeds' scenarios.
    let mut planned = config.clone();
    planned.scenario.gap_acceptance = None;
    assert_eq!(env::record_tv_trajectories(&planned, &config.tv_mpc, 20, 30, 500).unwrap(), recorded);
    let mut sim = Simulation::with_drivers(planned, DriverKind::CvMpc, DriverKind::Mpc).unwrap();
    let mut accepted = Simulation::with_drivers(config.clone(), DriverKind::CvMpc, DriverKind::Mpc).unwrap();
    assert!((500..520).any(|seed| sim.reset(Some(seed)).unwrap().clone() != *accepted.reset(Some(seed)).unwrap()));
    let mut changes = 0;
    for (e, recorded) in recorded.iter().enumerate() {
        let points = &recorded.points;
        let scenario = sim.reset(Some(500 + e as u64)).unwrap().clone();
        let tv = scenario.tv_task;
        // 0.1 s spacing at about the TV's speed; the pre-history is kept.
        let step = points[1][0] - points[0][0];
        assert!((step - 0.1 * scenario.tv_start.v).abs() < 0.5, "{step}");
        assert!((points[0][0] - (scenario.tv_start.x - 2.9 * scenario.tv_start.v)).abs() < 1e-9, "pre-history kept");
        let y0 = scenario.tv_start.y;
        match recorded.onset_index {
            None => assert_eq!(tv.target_lane, tv.lane, "episode {e}: a lane change without onset"),
            Some(onset) => {
                changes += 1;
                assert_ne!(tv.target_lane, tv.lane);
                // Straight up to the onset, off the line at it.
                assert!(
                    points[..onset].iter().all(|p| (p[1] - y0).abs() < 1e-4),
                    "episode {e}: turns before its onset"
                );
                assert!((points[onset][1] - y0).abs() > 1e-2, "episode {e}: no turn at the onset");
            }
        }
    }
    assert!(changes >= 10, "{changes} lane changes in 20 episodes");
}

#[test]
fn unset_mpc_lateral_bounds_follow_the_road_and_set_ones_are_kept() {
    let mut config = SimConfig::default();
    // The controller's own default (for an MPC used without a road) is what the env derives on the paper's road.
    assert_eq!(config.mpc(env::Role::Ev).bounds.lateral(), controller::PAPER_LATERAL_BOUNDS_M);
    assert_eq!(controller::PAPER_LATERAL_BOUNDS_M, (1.0, 14.75), "paper Sec. IV-B: l_veh and 3 w_lane - l_veh");
    config.road.lane_count = 10;
    assert_eq!(config.mpc(env::Role::Ev).bounds.lateral(), (1.0, 51.5), "half the vehicle width inside each edge");
    config.tv_mpc.bounds.y_max = Some(20.0);
    assert_eq!(config.mpc(env::Role::Tv).bounds.lateral(), (1.0, 20.0));
    // An MPC driven in the top lane of the ten: its reference is there, and no bound pushes it back.
    let mut sim = Simulation::with_drivers(config.clone(), DriverKind::Mpc, DriverKind::ConstantSpeed).unwrap();
    let mut scenario = Scenario::paper();
    scenario.ev_start = VehicleState::new(0.0, config.road.lane_center(8), 0.0, 20.0);
    scenario.ev_task = env::DrivingTask::keep_lane(9, 20.0);
    scenario.tv_start = VehicleState::new(60.0, config.road.lane_center(0), 0.0, 20.0);
    scenario.tv_task = env::DrivingTask::keep_lane(0, 20.0);
    sim.reset_to(scenario).unwrap();
    for _ in 0..30 {
        sim.step(None, None).unwrap();
    }
    let y = sim.state(env::Role::Ev).y;
    assert!((y - config.road.lane_center(9)).abs() < 0.2, "EV at y = {y}");
}

/// The condensed backend's warm start changes the work, not the result: along closed-loop episodes of
/// the GRU-MPC EV against the TV-MPC, each step is taken twice from the same state, by the warm-started
/// simulation and by a twin restored from its snapshot whose EV-MPC starts cold; they apply the same
/// inputs, and the warm-started EV-MPC needs fewer iterations (most calls have no active constraint
/// either way; the saving is in the calls where the safety rows bind at many steps, which a cold start
/// adds one by one). Compared call by call, not as two separate loops: two optima equal to the last
/// digits still part over a few seconds of closed loop (the GRU rounds its inputs to `f32`).
#[test]
fn warm_started_calls_equal_cold_ones_with_fewer_iterations() {
    let config = SimConfig::default();
    let mut cold_config = config.clone();
    cold_config.ev_mpc.solver.condensed.warm_start = false;
    let mut warm = Simulation::with_drivers(config, DriverKind::GruMpc, DriverKind::Mpc).unwrap();
    let mut cold = Simulation::with_drivers(cold_config, DriverKind::GruMpc, DriverKind::Mpc).unwrap();
    let (mut calls, mut warm_iterations, mut cold_iterations, mut worst) = (0, 0, 0, 0.0_f64);
    for seed in 0..20 {
        warm.reset(Some(seed)).unwrap();
        while !warm.is_terminated() && warm.steps_taken() < 50 {
            cold.restore(&warm.snapshot()).unwrap();
            let (w, c) = (warm.step(None, None).unwrap(), cold.step(None, None).unwrap());
            let difference =
                (w.ev_input.accel - c.ev_input.accel).abs().max((w.ev_input.steer - c.ev_input.steer).abs());
            assert!(difference < 1e-9, "seed {seed} step {}: {:?} vs {:?}", w.step, w.ev_input, c.ev_input);
            worst = worst.max(difference);
            warm_iterations += w.ev_mpc.expect("the EV is an MPC").iterations;
            cold_iterations += c.ev_mpc.expect("the EV is an MPC").iterations;
            calls += 1;
        }
    }
    eprintln!("{calls} EV calls: {warm_iterations} iterations warm-started, {cold_iterations} cold; inputs within {worst:.1e}");
    assert!(warm_iterations < cold_iterations, "{warm_iterations} vs {cold_iterations}");
}

#[test]
fn a_simulation_restored_from_its_json_snapshot_continues_bit_for_bit_for_every_driver_pair() {
    use env::SimulationSnapshot;
    let drivers = [
        DriverKind::Mpc,
        DriverKind::GruMpc,
        DriverKind::OracleMpc,
        DriverKind::ReactiveMpc,
        DriverKind::GameMpc,
        DriverKind::Scripted,
    ];
    for ev in drivers {
        for tv in [DriverKind::Mpc, DriverKind::OracleMpc, DriverKind::GameMpc, DriverKind::ConstantSpeed] {
            if ev == DriverKind::OracleMpc && tv == DriverKind::OracleMpc {
                continue; // each would need the other's future first
            }
            let mut original = Simulation::with_drivers(SimConfig::default(), ev, tv).unwrap();
            original.reset(Some(8)).unwrap();
            for _ in 0..10 {
                original.step(None, None).unwrap();
            }
            let json = serde_json::to_string(&original.snapshot()).unwrap();
            let mut copy = Simulation::with_drivers(SimConfig::default(), ev, tv).unwrap();
            copy.restore(&serde_json::from_str::<SimulationSnapshot>(&json).unwrap()).unwrap();
            for k in 0..15 {
                let (a, b) = (original.step(None, None).unwrap(), copy.step(None, None).unwrap());
                assert_eq!(
                    serde_json::to_value(&a).unwrap(),
                    serde_json::to_value(&b).unwrap(),
                    "{ev:?} vs {tv:?}, step {k}"
                );
                if a.terminated {
                    break;
                }
            }
        }
    }
}

/// A predictor that learns from its calls: constant velocity, biased sideways by how many calls it has
/// answered since its last reset, and counting its resets (shared between its clones).
#[derive(Clone)]
struct LearningPredictor {
    calls_since_reset: usize,
    resets: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    fail_reset: bool,
}

impl predictor::TrajectoryPredictor for LearningPredictor {
    fn name(&self) -> &str {
        "learning"
    }

    fn predict(
        &mut self,
        request: &predictor::PredictionRequest<'_>,
    ) -> Result<Vec<[f64; 2]>, predictor::PredictorError> {
        self.calls_since_reset += 1;
        let bias_m = 0.05 * self.calls_since_reset as f64;
        let cv = predictor::ConstantVelocity.predict(request)?;
        Ok(cv.into_iter().map(|[x, y]| [x, y + bias_m]).collect())
    }

    fn reset(&mut self) -> Result<(), predictor::PredictorError> {
        if self.fail_reset {
            return Err(predictor::PredictorError::failed("learning", "reset refused"));
        }
        self.calls_since_reset = 0;
        self.resets.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Ok(())
    }

    fn clone_box(&self) -> Box<dyn predictor::TrajectoryPredictor> {
        Box::new(self.clone())
    }
}

fn learning_sim(fail_reset: bool) -> (Simulation, std::sync::Arc<std::sync::atomic::AtomicUsize>) {
    let config = SimConfig::default();
    let resets = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let predictor = LearningPredictor { calls_since_reset: 0, resets: resets.clone(), fail_reset };
    let ev = env::MpcDriver::with_predictor(config.mpc(Role::Ev), Box::new(predictor)).unwrap();
    let tv = env::MpcDriver::new(config.mpc(Role::Tv)).unwrap();
    (Simulation::new(config, Some(Box::new(ev)), Some(Box::new(tv))).unwrap(), resets)
}

#[test]
fn a_predictor_that_learns_starts_every_episode_over_but_a_restored_one_continues() {
    let episode = |sim: &mut Simulation, seed| {
        sim.reset(Some(seed)).unwrap();
        serde_json::to_string(&rollout(sim, 25).unwrap()).unwrap()
    };
    let (mut reused, resets) = learning_sim(false);
    episode(&mut reused, 3);
    let after_another = episode(&mut reused, 9);
    assert_eq!(resets.load(std::sync::atomic::Ordering::SeqCst), 2, "one reset per episode");
    assert_eq!(after_another, episode(&mut learning_sim(false).0, 9), "the first episode leaked into the second");

    // A snapshot mid-episode restores the predictor's memory with the driver's clone, without a reset.
    reused.reset(Some(9)).unwrap();
    for _ in 0..10 {
        reused.step(None, None).unwrap();
    }
    let mut copy = reused.clone();
    let resets_before = resets.load(std::sync::atomic::Ordering::SeqCst);
    copy.restore(&reused.snapshot()).unwrap();
    assert_eq!(resets.load(std::sync::atomic::Ordering::SeqCst), resets_before, "a restore is no new episode");
    for k in 0..10 {
        let (a, b) = (reused.step(None, None).unwrap(), copy.step(None, None).unwrap());
        assert_eq!(serde_json::to_value(&a).unwrap(), serde_json::to_value(&b).unwrap(), "step {k}");
    }
}

#[test]
fn a_predictor_whose_reset_fails_names_the_driver_and_the_episode_does_not_start() {
    let (mut sim, _) = learning_sim(true);
    match sim.reset(Some(1)) {
        Err(EnvError::Driver { vehicle, reason, .. }) => {
            assert_eq!(vehicle, "learning_mpc");
            assert!(reason.contains("reset refused"), "{reason}");
        }
        other => panic!("expected a driver error, got {other:?}"),
    }
    assert!(matches!(sim.step(None, None), Err(EnvError::State(_))));
}

#[test]
fn a_supplied_prediction_replaces_the_predictors_call_in_its_own_context_only() {
    use predictor::TrajectoryPredictor;
    let mut original = sim(DriverKind::GruMpc, DriverKind::Mpc);
    original.reset(Some(4)).unwrap();
    for _ in 0..6 {
        original.step(None, None).unwrap();
    }
    let answer = |s: &Simulation, predictor: &mut dyn TrajectoryPredictor| {
        predictor.predict(&s.prediction_request(Role::Ev).expect("the GRU-MPC asks")).unwrap()
    };
    assert!(original.prediction_request(Role::Tv).is_none(), "the TV-MPC has no predictor");
    let step = |s: &mut Simulation| serde_json::to_value(s.step(None, None).unwrap()).unwrap();

    // The GRU's own answer, supplied, gives the step the GRU's call gives.
    let mut supplied = original.clone();
    let gru = answer(&supplied, &mut predictor::GruPredictor::shipped());
    supplied.supply_prediction(Role::Ev, gru).unwrap();
    assert_eq!(step(&mut supplied), step(&mut original.clone()));

    // Another answer is used instead of the predictor's ...
    let mut other = original.clone();
    let cv = answer(&other, &mut predictor::ConstantVelocity);
    other.supply_prediction(Role::Ev, cv.clone()).unwrap();
    let with_cv = step(&mut other);
    assert_eq!(with_cv["ev_prediction_of_tv"], serde_json::to_value(&cv).unwrap());
    assert_ne!(with_cv, step(&mut original.clone()));
    // ... but only in the context it answers: after a step in which the EV took an external input (its
    // driver did not act), the driver's next act asks its predictor again.
    let external = ControlInput::new(0.5, 0.0);
    let mut stale = original.clone();
    stale.supply_prediction(Role::Ev, cv.clone()).unwrap();
    stale.step(Some(external), None).unwrap();
    let mut unsupplied = original.clone();
    unsupplied.step(Some(external), None).unwrap();
    assert_eq!(step(&mut stale), step(&mut unsupplied));
    assert!(original.supply_prediction(Role::Ev, cv[..3].to_vec()).is_err());
    assert!(original.supply_prediction(Role::Tv, cv).is_err());
}

/// `DriverKind::reads_safety_hedges` says which EV drivers a hedge of the EV's MPC config changes (the
/// `interaction` command gives those a row per hedge): on the paper scenario, a growing prediction margin
/// moves exactly those drivers' EVs, and the onset hedge none of the others.
#[test]
fn the_safety_hedges_change_exactly_the_drivers_that_read_them() {
    let mut margin = SimConfig::default();
    margin.ev_mpc.safety.prediction_margin.lateral_m_per_s = 2.0;
    // Nor does the onset hedge change the others (of those that read the hedges, it leaves the CV-MPC as
    // it is too: its alternative is its own prediction).
    let mut no_onset_hedge = SimConfig::default();
    no_onset_hedge.ev_mpc.safety.onset_hedge = controller::OnsetHedge::None;
    let ev_states = |config: &SimConfig, kind: DriverKind| {
        let mut s = Simulation::with_drivers(config.clone(), kind, DriverKind::Mpc).unwrap();
        s.reset_to(Scenario::paper()).unwrap();
        let mut states = Vec::new();
        while !s.is_terminated() && s.steps_taken() < 11 {
            states.push(s.step(None, None).unwrap().ev_state);
        }
        states
    };
    for kind in DriverKind::ALL.into_iter().filter(|&k| k != DriverKind::External) {
        let default = ev_states(&SimConfig::default(), kind);
        assert_eq!(default != ev_states(&margin, kind), kind.reads_safety_hedges(), "{kind}");
        if !kind.reads_safety_hedges() {
            assert_eq!(default, ev_states(&no_onset_hedge, kind), "{kind}");
        }
    }
}
