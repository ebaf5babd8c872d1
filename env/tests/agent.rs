//! The agent-facing environment: action mapping, observations, batches and their autoreset modes.

use env::agent::{render_rgb, AgentEnv, AgentEnvConfig, AutoresetMode, BatchAgentEnv, ObservationConfig};
use env::{DriverKind, DriverRegistry, EnvError, Role, Scenario};

#[test]
fn normalised_actions_map_onto_the_input_bounds_and_baselines_map_back() {
    let mut env = AgentEnv::new(AgentEnvConfig::default()).unwrap();
    env.reset(None, Some(Scenario::paper())).unwrap();
    let step = env.step(&[[-1.0, 1.0]]).unwrap();
    assert_eq!(<[f64; 2]>::from(step.info.record.ev_input), [-9.0, 0.52]);
    env.reset(None, Some(Scenario::paper())).unwrap();
    let step = env.step(&[[3.0, 0.0]]).unwrap();
    assert_eq!(step.info.record.ev_input.accel, 6.0, "clipped to [-1, 1] first");
    assert!(matches!(env.step(&[[f64::NAN, 0.0]]), Err(EnvError::InvalidAction { .. })));
    assert!(env.step(&[[0.0, 0.0], [0.0, 0.0]]).is_err());
    // The GRU-MPC baseline's action, applied, reproduces the GRU-MPC driver's input.
    env.reset(None, Some(Scenario::paper())).unwrap();
    let a = env.baseline_action(Role::Ev, &DriverKind::GruMpc.into()).unwrap();
    let step = env.step(&[a]).unwrap();
    let mut reference =
        env::Simulation::with_drivers(env::SimConfig::default(), DriverKind::GruMpc, DriverKind::Mpc).unwrap();
    reference.reset_to(Scenario::paper()).unwrap();
    let r = reference.step(None, None).unwrap();
    assert!(
        (step.info.record.ev_input.accel - r.ev_input.accel).abs() < 1e-12
            && (step.info.record.ev_input.steer - r.ev_input.steer).abs() < 1e-12
    );
}

#[test]
fn observations_are_ego_centric_and_inside_their_bounds() {
    let config = AgentEnvConfig {
        agents: vec![Role::Ev, Role::Tv],
        observation: ObservationConfig { history: true, prediction: true },
        ..AgentEnvConfig::default()
    };
    let mut env = AgentEnv::new(config).unwrap();
    let obs = env.reset(None, Some(Scenario::paper())).unwrap();
    let layout = env.layout();
    assert_eq!(obs.len(), 2);
    assert_eq!(obs[0].len(), 88);
    let (lo, hi) = layout.bounds();
    for o in &obs {
        assert!(o.iter().zip(&lo).zip(&hi).all(|((v, l), h)| v >= l && v <= h));
    }
    // EV view: TV 8 m ahead, 5.25 m to the right; TV view: the mirror image.
    assert_eq!(&obs[0][..8], &[7.875, 0.0, 20.0, 7.875, 8.0, -5.25, 0.0, 18.0]);
    assert_eq!(&obs[1][4..6], &[-8.0, 5.25]);
    // The last history point of the other vehicle is its current position (dx, dy) = (8, -5.25).
    assert_eq!(&obs[0][8 + 58..8 + 60], &[8.0, -5.25]);
}

#[test]
fn batch_autoreset_modes() {
    let config = AgentEnvConfig { max_episode_steps: 2, ..AgentEnvConfig::default() };
    for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
        let mut batch = BatchAgentEnv::new(&config, 3, mode, &[DriverRegistry::new()]).unwrap();
        let actions = vec![[0.0, 0.0]; 3];
        // Before a reset a step would start episodes the caller never saw: refused, as a single env does.
        assert!(matches!(batch.step(&actions), Err(EnvError::State(m)) if m.contains("no episode has started")));
        let mut restored = BatchAgentEnv::restore(&batch.snapshot(), &[DriverRegistry::new()]).unwrap();
        assert!(restored.step(&actions).is_err(), "and so does its restored copy");
        batch.reset(Some(&[0, 1, 2])).unwrap();
        assert!(batch.reset(Some(&[0, 1])).is_err(), "one seed per environment");
        batch.step(&actions).unwrap();
        let second = batch.step(&actions).unwrap().clone();
        assert_eq!(second.truncated, vec![true; 3]);
        let third = batch.step(&actions).unwrap();
        match mode {
            AutoresetMode::NextStep => {
                assert!((0..3).all(|i| second.final_observation(i).is_none()));
                assert!(third.infos.iter().all(Option::is_none), "the step after the end resets");
                assert_eq!(third.rewards, vec![0.0; 3]);
            }
            AutoresetMode::SameStep => {
                // The row is the new episode's first observation, the final one the old episode's last.
                for i in 0..3 {
                    let last = second.final_observation(i).expect("the episode ended");
                    assert_eq!(last.len(), second.observations.len() / 3);
                    assert_ne!(last, &second.observations[i * last.len()..(i + 1) * last.len()]);
                }
                assert!(third.infos.iter().all(Option::is_some), "already reset: this is a real step");
            }
        }
        assert!(batch.step(&actions[..2]).is_err());
    }
    assert!(BatchAgentEnv::new(
        &AgentEnvConfig { agents: vec![Role::Ev, Role::Tv], ..AgentEnvConfig::default() },
        2,
        AutoresetMode::NextStep,
        &[DriverRegistry::new()]
    )
    .is_err());
    // One registry shared by every environment, or one per environment: any other count names the field.
    let two = [DriverRegistry::new(), DriverRegistry::new()];
    for n in [1, 3] {
        let made = BatchAgentEnv::new(&AgentEnvConfig::default(), n, AutoresetMode::NextStep, &two);
        assert!(matches!(&made, Err(EnvError::Config { field, .. }) if field == "drivers"), "{n}: {:?}", made.err());
    }
    assert!(BatchAgentEnv::new(&AgentEnvConfig::default(), 2, AutoresetMode::NextStep, &two).is_ok());
}

#[test]
fn a_new_batch_reset_without_seeds_plays_a_different_episode_in_each_environment() {
    let config = AgentEnvConfig::default();
    let mut batch = BatchAgentEnv::new(&config, 4, AutoresetMode::NextStep, &[DriverRegistry::new()]).unwrap();
    batch.reset(None).unwrap();
    let scenarios: Vec<Scenario> = batch.envs().map(|e| e.simulation().scenario().unwrap().clone()).collect();
    for i in 0..4 {
        assert!(scenarios[..i].iter().all(|s| *s != scenarios[i]), "environment {i} repeats an episode");
    }
    // The first environment's stream is a single environment's.
    let mut single = AgentEnv::new(config).unwrap();
    single.reset(None, None).unwrap();
    assert_eq!(single.simulation().scenario(), Some(&scenarios[0]));
}

#[test]
fn invalid_agent_configs_name_the_field() {
    let bad = [
        (AgentEnvConfig { agents: vec![], ..AgentEnvConfig::default() }, "agents"),
        (AgentEnvConfig { agents: vec![Role::Ev, Role::Ev], ..AgentEnvConfig::default() }, "agents"),
        (AgentEnvConfig { tv_driver: DriverKind::External.into(), ..AgentEnvConfig::default() }, "tv_driver"),
        (AgentEnvConfig { max_episode_steps: 0, ..AgentEnvConfig::default() }, "max_episode_steps"),
    ];
    for (config, field) in bad {
        match AgentEnv::new(config) {
            Err(EnvError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {:?}", other.err()),
        }
    }
}

#[test]
fn frames_have_the_requested_size_and_show_both_vehicles() {
    let mut env = AgentEnv::new(AgentEnvConfig::default()).unwrap();
    env.reset(None, Some(Scenario::paper())).unwrap();
    let frame = render_rgb(env.simulation(), None, 320, 100, &[]);
    assert_eq!(frame.len(), 320 * 100 * 3);
    let blue = frame.chunks_exact(3).filter(|p| p[2] > 200 && p[0] < 80).count();
    let red = frame.chunks_exact(3).filter(|p| p[0] > 200 && p[1] < 80).count();
    assert!(blue > 20 && red > 20, "blue {blue} red {red}");
}

/// The HUD draws its lines as near-white text on a dark box in the top-left corner, and nothing else
/// changes: the rest of the frame is the frame without it.
#[test]
fn the_hud_writes_its_lines_in_the_top_left_corner_only() {
    let mut env = AgentEnv::new(AgentEnvConfig::default()).unwrap();
    env.reset(None, Some(Scenario::paper())).unwrap();
    let (w, h) = (640usize, 200usize);
    let plain = render_rgb(env.simulation(), None, w as u32, h as u32, &[]);
    let hud =
        render_rgb(env.simulation(), None, w as u32, h as u32, &["t = 0.0 s".into(), "EV 20.0 m/s  agent".into()]);
    let pixel = |f: &[u8], x: usize, y: usize| [f[3 * (y * w + x)], f[3 * (y * w + x) + 1], f[3 * (y * w + x) + 2]];
    let (mut changed_outside, mut white_inside) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (pixel(&plain, x, y), pixel(&hud, x, y));
            if x < 200 && y < 50 {
                white_inside += (b.iter().all(|&c| c > 200)) as usize;
            } else if a != b {
                changed_outside += 1;
            }
        }
    }
    assert_eq!(changed_outside, 0, "the HUD stays in its corner");
    assert!(white_inside > 50, "{white_inside} text pixels");
}

#[test]
fn the_ev_drivers_latest_prediction_of_the_tv_is_kept_for_rendering() {
    // The agent drives the TV, so the EV is the GRU-MPC driver, which predicts the TV.
    let mut env = AgentEnv::new(AgentEnvConfig { agents: vec![Role::Tv], ..AgentEnvConfig::default() }).unwrap();
    env.reset(None, Some(Scenario::paper())).unwrap();
    assert_eq!(env.last_tv_prediction(), None, "no prediction before the first step");
    let step = env.step(&[[0.0, 0.0]]).unwrap();
    let predicted = step.info.record.ev_prediction_of_tv.expect("the GRU-MPC EV predicts the TV");
    assert_eq!(env.last_tv_prediction(), Some(predicted.as_slice()));
    env.reset(None, Some(Scenario::paper())).unwrap();
    assert_eq!(env.last_tv_prediction(), None, "reset forgets it");
    // An agent-driven EV predicts nothing.
    let mut env = AgentEnv::new(AgentEnvConfig::default()).unwrap();
    env.reset(None, Some(Scenario::paper())).unwrap();
    env.step(&[[0.0, 0.0]]).unwrap();
    assert_eq!(env.last_tv_prediction(), None);
}

#[test]
fn observation_bounds_follow_the_road_and_the_speed_bounds() {
    // Ten lanes: an EV in the top lane (y = 49.875) is observed as it is, not clipped to the 3-lane road.
    let mut config = AgentEnvConfig::default();
    config.sim.road.lane_count = 10;
    let env = AgentEnv::new(config).unwrap();
    let (lo, hi) = env.layout().bounds();
    let width = 10.0 * 5.25;
    assert_eq!((lo[0], hi[0]), (-width as f32, 2.0 * width as f32), "ego_y");
    assert_eq!((lo[3], hi[3]), (0.0, width as f32), "ego_y_ref");
    assert_eq!((lo[5], hi[5]), (-2.0 * width as f32, 2.0 * width as f32), "other_dy");
    assert_eq!(hi[2], 80.0, "ego_v: the MPCs' v_max 70 + 10");
    let layout = env.layout();
    let top_lane = controller::VehicleState::new(0.0, 49.875, 0.0, 20.0);
    let other = controller::VehicleState::new(10.0, 2.625, 0.0, 20.0);
    let obs = layout.build(&top_lane, 49.875, &other, &[[10.0, 2.625]; 30], None);
    assert_eq!((obs[0], obs[3], obs[5]), (49.875, 49.875, 2.625 - 49.875));
}

#[test]
fn a_missing_or_short_prediction_is_padded_with_its_last_point_not_zeros() {
    let config = AgentEnvConfig {
        observation: ObservationConfig { history: false, prediction: true },
        ..AgentEnvConfig::default()
    };
    let layout = AgentEnv::new(config).unwrap().layout();
    let ego = controller::VehicleState::new(0.0, 7.875, 0.0, 20.0);
    let other = controller::VehicleState::new(12.0, 2.625, 0.0, 18.0);
    let none = layout.build(&ego, 7.875, &other, &[], None);
    for k in 0..10 {
        assert_eq!(&none[8 + 2 * k..10 + 2 * k], &[12.0, -5.25], "no prediction: the other's current position");
    }
    let short = layout.build(&ego, 7.875, &other, &[], Some(&[[15.0, 3.0], [18.0, 4.0]]));
    assert_eq!(&short[8..12], &[15.0, -4.875, 18.0, -3.875]);
    assert_eq!(&short[26..28], &[18.0, -3.875], "padded with the last predicted point");
}

#[test]
fn a_restored_snapshot_continues_bit_for_bit_across_steps_baselines_and_resets() {
    let config = AgentEnvConfig {
        observation: ObservationConfig { history: true, prediction: true },
        ..AgentEnvConfig::default()
    };
    let mut original = AgentEnv::new(config).unwrap();
    original.reset(Some(11), None).unwrap();
    for k in 0..7 {
        let a = original.baseline_action(Role::Ev, &DriverKind::GruMpc.into()).unwrap();
        original.step(&[[a[0], (k as f64 * 0.37).sin() * 0.2]]).unwrap();
    }
    let snapshot = original.snapshot();
    let json = serde_json::to_string(&snapshot).unwrap();
    let mut copy = AgentEnv::restore(&serde_json::from_str(&json).unwrap(), DriverRegistry::new()).unwrap();
    for k in 0..40 {
        if k == 20 {
            // A reset without seed continues the random stream: the copy draws the same scenario.
            assert_eq!(original.reset(None, None).unwrap(), copy.reset(None, None).unwrap());
            continue;
        }
        let (a, b) = (
            original.baseline_action(Role::Ev, &DriverKind::GruMpc.into()).unwrap(),
            copy.baseline_action(Role::Ev, &DriverKind::GruMpc.into()).unwrap(),
        );
        assert_eq!(a, b, "baseline action at step {k}");
        let (x, y) = (original.step(&[a]).unwrap(), copy.step(&[b]).unwrap());
        assert_eq!(without_wall_clock_agent(&x), without_wall_clock_agent(&y), "step {k}");
        if x.terminated {
            break;
        }
    }
    // Compared as JSON: the records' wall-clock solve times are not part of the state.
    assert_eq!(serde_json::to_string(&original.snapshot()).unwrap(), serde_json::to_string(&copy.snapshot()).unwrap());
}

#[test]
fn a_restored_batch_continues_bit_for_bit() {
    let config = AgentEnvConfig { max_episode_steps: 6, ..AgentEnvConfig::default() };
    let mut batch = BatchAgentEnv::new(&config, 3, AutoresetMode::NextStep, &[DriverRegistry::new()]).unwrap();
    batch.reset(Some(&[4, 5, 6])).unwrap();
    let actions = [[0.2, 0.05], [-0.3, 0.0], [0.0, -0.1]];
    for _ in 0..4 {
        batch.step(&actions).unwrap();
    }
    // Through the binary form, as pickling does.
    let snapshot = env::agent::BatchSnapshot::from_bytes(&batch.snapshot().to_bytes().unwrap()).unwrap();
    let mut copy = BatchAgentEnv::restore(&snapshot, &[DriverRegistry::new()]).unwrap();
    for k in 0..12 {
        let (x, y) = (batch.step(&actions).unwrap(), copy.step(&actions).unwrap());
        assert_eq!(without_wall_clock_batch(x), without_wall_clock_batch(y), "step {k} (autoresets included)");
    }
}

/// A step's content without the wall-clock solve times (serialisation skips them).
fn without_wall_clock_agent(step: &env::agent::AgentStep) -> (Vec<Vec<f32>>, Vec<f64>, bool, serde_json::Value) {
    (step.observations.clone(), step.rewards.clone(), step.terminated, serde_json::to_value(&step.info).unwrap())
}

fn without_wall_clock_batch(
    step: &env::agent::BatchStep,
) -> (Vec<f32>, Vec<f64>, Vec<bool>, Vec<bool>, serde_json::Value) {
    (
        step.observations.clone(),
        step.rewards.clone(),
        step.terminated.clone(),
        step.truncated.clone(),
        serde_json::to_value(&step.infos).unwrap(),
    )
}

#[test]
fn meta_actions_change_the_reference_as_documented_and_the_mpc_executes_it() {
    use env::agent::{ActionKind, META_ACTIONS, META_SPEED_STEP_M_S};
    assert_eq!(META_ACTIONS[0], "keep");
    let config = AgentEnvConfig { action: ActionKind::Meta, ..AgentEnvConfig::default() };
    let mut env = AgentEnv::new(config).unwrap();
    env.reset(None, Some(Scenario::paper())).unwrap();
    assert_eq!(env.meta_references(), vec![(1, 20.0)], "the paper EV keeps the middle lane at 20 m/s");
    let expected = [
        (0, (1, 20.0)),
        (1, (2, 20.0)),
        (1, (2, 20.0)),
        (2, (1, 20.0)),
        (2, (0, 20.0)),
        (3, (0, 22.0)),
        (4, (0, 20.0)),
    ];
    for (action, reference) in expected {
        env.step_meta(&[action]).unwrap();
        let r = env.meta_references()[0];
        assert_eq!((r.0, r.1), (reference.0, reference.1), "after action {} ({})", action, META_ACTIONS[action]);
    }
    assert_eq!(META_SPEED_STEP_M_S, 2.0);
    // Invalid indices and continuous actions are refused without changing anything.
    let before = env.snapshot();
    assert!(matches!(env.step_meta(&[5]), Err(EnvError::InvalidAction { .. })));
    assert!(matches!(env.step(&[[0.0, 0.0]]), Err(EnvError::InvalidAction { .. })));
    assert_eq!(env.snapshot(), before);
}

#[test]
fn meta_lane_left_moves_the_ev_into_the_upper_lane_and_keep_holds_it() {
    use env::agent::ActionKind;
    let config = AgentEnvConfig { action: ActionKind::Meta, ..AgentEnvConfig::default() };
    let mut env = AgentEnv::new(config).unwrap();
    env.reset(None, Some(Scenario::paper())).unwrap();
    let (lane, road) = (env.meta_references()[0].0, env.simulation().config().road);
    env.step_meta(&[1]).unwrap();
    for _ in 0..20 {
        let step = env.step_meta(&[0]).unwrap();
        assert!(!step.terminated);
    }
    let y = env.simulation().state(Role::Ev).y;
    assert!(
        (y - road.lane_center(lane + 1)).abs() < 0.3,
        "EV at y = {y}, target lane centre {}",
        road.lane_center(lane + 1)
    );
}

#[test]
fn a_snapshot_taken_between_meta_actions_continues_bit_for_bit() {
    use env::agent::ActionKind;
    let config = AgentEnvConfig { action: ActionKind::Meta, ..AgentEnvConfig::default() };
    let mut env = AgentEnv::new(config).unwrap();
    env.reset(Some(9), None).unwrap();
    for a in [1, 0, 3, 0] {
        env.step_meta(&[a]).unwrap();
    }
    let mut copy = AgentEnv::restore(&env.snapshot(), DriverRegistry::new()).unwrap();
    assert_eq!(env.meta_references(), copy.meta_references());
    for a in [2, 0, 4, 0, 0] {
        let (x, y) = (env.step_meta(&[a]).unwrap(), copy.step_meta(&[a]).unwrap());
        assert_eq!(without_wall_clock_agent(&x), without_wall_clock_agent(&y));
    }
}

#[test]
fn a_history_spacing_the_gru_cannot_read_is_rejected_at_construction() {
    let mut config = AgentEnvConfig::default(); // the EV is the agent; the TV-MPC needs no GRU
    config.sim.history_dt_s = 0.2;
    assert!(AgentEnv::new(config.clone()).is_ok());
    config.observation.prediction = true;
    match AgentEnv::new(config) {
        Err(EnvError::Config { field, .. }) => assert_eq!(field, "sim.history_dt_s"),
        other => panic!("accepted or wrong error: {:?}", other.err()),
    }
}

#[test]
fn a_history_shorter_than_the_gru_reads_is_refused_where_a_gru_driver_is_built() {
    let sim = env::SimConfig { history_len: 10, ..env::SimConfig::default() };
    assert!(env::Simulation::with_drivers(sim.clone(), DriverKind::CvMpc, DriverKind::Mpc).is_ok());
    match env::Simulation::with_drivers(sim.clone(), DriverKind::GruMpc, DriverKind::Mpc) {
        Err(EnvError::Config { field, reason }) => {
            assert_eq!(field, "history_len");
            assert!(reason.contains("reads 30 points, got 10"), "{reason}");
        }
        other => panic!("accepted or wrong error: {:?}", other.err()),
    }
    let config = AgentEnvConfig { sim, action: env::agent::ActionKind::Meta, ..AgentEnvConfig::default() };
    assert!(matches!(AgentEnv::new(config), Err(EnvError::Config { field, .. }) if field == "sim.history_len"));
}

#[test]
fn a_single_environment_truncates_at_its_step_limit_and_a_restored_copy_too() {
    let config = AgentEnvConfig { max_episode_steps: 6, ..AgentEnvConfig::default() };
    let mut env = AgentEnv::new(config).unwrap();
    env.reset(Some(3), None).unwrap();
    for _ in 0..4 {
        assert!(!env.step(&[[0.0, 0.0]]).unwrap().truncated);
    }
    let mut copy = AgentEnv::restore(&env.snapshot(), DriverRegistry::new()).unwrap();
    for e in [&mut env, &mut copy] {
        assert!(!e.step(&[[0.0, 0.0]]).unwrap().truncated);
        let last = e.step(&[[0.0, 0.0]]).unwrap();
        assert!(last.truncated && !last.terminated && last.info.record.step == 6);
        assert!(matches!(e.step(&[[0.0, 0.0]]), Err(EnvError::State(m)) if m.contains("max_episode_steps")));
    }
    assert!(matches!(
        AgentEnv::new(AgentEnvConfig { max_episode_steps: 0, ..AgentEnvConfig::default() }),
        Err(EnvError::Config { field, .. }) if field == "max_episode_steps"
    ));
}

/// A registered driver: the built-in constant-speed driver under another name, counting its builds.
fn counting_registry(builds: std::sync::Arc<std::sync::atomic::AtomicUsize>) -> DriverRegistry {
    let mut registry = DriverRegistry::new();
    let factory: env::DriverFactory = std::sync::Arc::new(move |sim: &env::SimConfig, role: Role| {
        builds.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Ok(DriverKind::CvMpc.build(sim, role)?.unwrap())
    });
    registry.register("my_cv", factory).unwrap();
    registry
}

#[test]
fn a_registered_driver_drives_like_the_built_in_it_wraps_in_configs_baselines_and_snapshots() {
    let builds = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let registry = counting_registry(builds.clone());
    let config =
        |ev: &str| AgentEnvConfig { agents: vec![Role::Tv], ev_driver: ev.into(), ..AgentEnvConfig::default() };
    let mut mine = AgentEnv::with_registry(config("my_cv"), registry.clone()).unwrap();
    let mut builtin = AgentEnv::new(config("cv_mpc")).unwrap();
    mine.reset(Some(9), None).unwrap();
    builtin.reset(Some(9), None).unwrap();
    for _ in 0..8 {
        let (a, b) = (mine.step(&[[0.1, 0.0]]).unwrap(), builtin.step(&[[0.1, 0.0]]).unwrap());
        assert_eq!(a.info.record.ev_input, b.info.record.ev_input);
        assert_eq!(
            mine.baseline_action(Role::Tv, &"my_cv".into()).unwrap(),
            builtin.baseline_action(Role::Tv, &"cv_mpc".into()).unwrap()
        );
    }
    assert_eq!(builds.load(std::sync::atomic::Ordering::SeqCst), 2, "one driver for the EV, one for the baseline");
    // A snapshot names the registered driver; restoring it needs the registry.
    let snapshot = mine.snapshot();
    assert!(
        matches!(AgentEnv::restore(&snapshot, DriverRegistry::new()), Err(EnvError::Config { field, reason }) if field == "ev_driver" && reason.contains("my_cv"))
    );
    let mut copy = AgentEnv::restore(&snapshot, registry).unwrap();
    assert_eq!(
        copy.step(&[[0.0, 0.0]]).unwrap().info.record.ev_input,
        mine.step(&[[0.0, 0.0]]).unwrap().info.record.ev_input
    );
    // Names: taken, empty or odd ones are refused; an unknown name lists what exists.
    let mut r = DriverRegistry::new();
    let noop: env::DriverFactory =
        std::sync::Arc::new(|_: &env::SimConfig, _: Role| Err(EnvError::State("unused".into())));
    assert!(
        r.register("gru_mpc", noop.clone()).is_err()
            && r.register("", noop.clone()).is_err()
            && r.register("a b", noop.clone()).is_err()
    );
    r.register("ok-1", noop.clone()).unwrap();
    assert!(r.register("ok-1", noop).is_err());
    match AgentEnv::with_registry(config("typo"), r) {
        Err(EnvError::Config { field, reason }) => {
            assert!(field == "ev_driver" && reason.contains("gru_mpc") && reason.contains("ok-1"), "{reason}")
        }
        other => panic!("expected a config error, got {:?}", other.err()),
    }
}

/// An environment whose agent drives `agent` and whose other vehicle has `driver`, with `action`.
fn every_driver_env(agent: Role, driver: DriverKind, action: env::agent::ActionKind) -> AgentEnv {
    let other: env::DriverName = driver.into();
    let config = AgentEnvConfig {
        agents: vec![agent],
        ev_driver: if agent == Role::Ev { DriverKind::External.into() } else { other.clone() },
        tv_driver: if agent == Role::Tv { DriverKind::External.into() } else { other },
        action,
        ..AgentEnvConfig::default()
    };
    AgentEnv::new(config).unwrap()
}

/// The agent's action at step `k`: a fixed, varied sequence (meta-actions cycle through all five).
fn step_with(env: &mut AgentEnv, k: usize) -> Result<env::agent::AgentStep, EnvError> {
    if env.config().action == env::agent::ActionKind::Meta {
        env.step_meta(&[[0, 3, 1, 0, 4, 2][k % 6]])
    } else {
        env.step(&[[(k as f64 * 0.7).sin() * 0.3, (k as f64 * 0.37).cos() * 0.05]])
    }
}

#[test]
fn every_driver_and_action_kind_continues_bit_for_bit_from_a_json_or_binary_snapshot_at_steps_0_10_and_49() {
    use env::agent::{ActionKind, AgentEnvSnapshot};
    let drivers = [
        DriverKind::Mpc,
        DriverKind::GruMpc,
        // (`oracle_mpc` needs the other vehicle to have a driver: tests/simulation.rs covers it.)
        DriverKind::CvMpc,
        DriverKind::ReactiveMpc,
        DriverKind::GameMpc,
        DriverKind::Scripted,
        DriverKind::ConstantSpeed,
    ];
    for agent in [Role::Ev, Role::Tv] {
        for driver in drivers {
            for action in [ActionKind::Continuous, ActionKind::Meta] {
                for at in [0, 10, 49] {
                    let mut original = every_driver_env(agent, driver, action);
                    original.reset(Some(3), None).unwrap();
                    let mut ended = false;
                    for k in 0..at {
                        let step = step_with(&mut original, k).unwrap();
                        if step.terminated {
                            ended = true;
                            break;
                        }
                    }
                    let what = format!("{agent:?} agent, {driver:?}, {action:?}, snapshot at step {at}");
                    let snapshot = original.snapshot();
                    let json = serde_json::to_string(&snapshot).unwrap();
                    let bytes = snapshot.to_bytes().unwrap();
                    let from_bytes = AgentEnvSnapshot::from_bytes(&bytes).unwrap();
                    assert_eq!(from_bytes.to_bytes().unwrap(), bytes, "{what}: the binary form reads back exactly");
                    let from_json: AgentEnvSnapshot = serde_json::from_str(&json).unwrap();
                    let mut copies =
                        [from_json, from_bytes].map(|s| AgentEnv::restore(&s, DriverRegistry::new()).unwrap());
                    for copy in &copies {
                        assert_eq!(json, serde_json::to_string(&copy.snapshot()).unwrap(), "{what}: the same state");
                    }
                    for k in at..at + 12 {
                        let x = step_with(&mut original, k);
                        let ys = copies.each_mut().map(|copy| step_with(copy, k));
                        let mut done = false;
                        for y in ys {
                            match (&x, y) {
                                (Ok(x), Ok(y)) => {
                                    assert_eq!(
                                        without_wall_clock_agent(x),
                                        without_wall_clock_agent(&y),
                                        "{what}, step {k}"
                                    );
                                    assert_eq!(x.truncated, y.truncated, "{what}, step {k}: truncated alike");
                                    done = x.terminated || x.truncated;
                                }
                                // Both refuse a step after the episode ended or was truncated.
                                (Err(a), Err(b)) => {
                                    assert!(ended || k >= 50, "{what}: {a}");
                                    assert_eq!(a.to_string(), b.to_string());
                                    done = true;
                                }
                                (x, y) => panic!("{what}, step {k}: {:?} vs {:?}", x.is_ok(), y.is_ok()),
                            }
                        }
                        if done {
                            break;
                        }
                    }
                    // The next episodes come from the same random stream.
                    let next = original.reset(None, None).unwrap();
                    for copy in &mut copies {
                        assert_eq!(next, copy.reset(None, None).unwrap(), "{what}");
                    }
                }
            }
        }
    }
}

#[test]
fn a_tampered_or_foreign_snapshot_is_refused_naming_what_is_wrong() {
    let mut env = every_driver_env(Role::Ev, DriverKind::GameMpc, env::agent::ActionKind::Continuous);
    env.reset(Some(1), None).unwrap();
    for k in 0..5 {
        step_with(&mut env, k).unwrap();
    }
    let good = serde_json::to_value(env.snapshot()).unwrap();
    let refused = |edit: &dyn Fn(&mut serde_json::Value)| -> String {
        let mut v = good.clone();
        edit(&mut v);
        match serde_json::from_value::<env::agent::AgentEnvSnapshot>(v) {
            Err(e) => e.to_string(),
            Ok(s) => AgentEnv::restore(&s, DriverRegistry::new()).err().map(|e| e.to_string()).unwrap_or_default(),
        }
    };
    assert!(refused(&|v| v["version"] = 2.into()).contains("state.version"));
    assert!(refused(&|v| v["sim"]["tv"]["history"].as_array_mut().unwrap().truncate(3)).contains("state.tv.history"));
    assert!(refused(&|v| v["sim"]["tv"]["driver"] = serde_json::json!("stateless")).contains("game state"));
    assert!(refused(&|v| v["sim"]["ev"]["driver"] = serde_json::json!("stateless")).contains("state.ev.driver"));
    assert!(refused(&|v| v["sim"]["tv"]["driver"]["game"]["other_plan"] = serde_json::json!([[0.0, 0.0]]))
        .contains("other_plan"));
    assert!(refused(&|v| v["trajectory"]["ev_states"].as_array_mut().unwrap().truncate(2)).contains("state.trajectory"));
    assert!(refused(&|v| v["surprise"] = 1.into()).contains("unknown field"));
    // An episode whose record is missing, or that ended without a reason in it.
    assert!(refused(&|v| v["trajectory"] = serde_json::Value::Null).contains("needs its record"));
    assert!(refused(&|v| v["sim"]["scenario"] = serde_json::Value::Null).contains("no episode under way"));
    assert!(refused(&|v| v["sim"]["terminated"] = true.into()).contains("state.sim.terminated"));
    // Values no simulation reaches.
    assert!(refused(&|v| v["sim"]["time_s"] = (-5.0).into()).contains("state.time_s"));
    assert!(
        refused(&|v| v["sim"]["steps_taken"] = 1_000_000.into()).contains("state.time_s"),
        "clock and count disagree"
    );
    assert!(refused(&|v| v["sim"]["ev"]["state"][0] = (-1e300).into()).contains("state.ev.state"));
    assert!(refused(&|v| v["sim"]["tv"]["state"][2] = 4.0.into()).contains("state.tv.state"));
    assert!(refused(&|v| v["sim"]["tv"]["state"][3] = (-1.0).into()).contains("state.tv.state"));
    assert!(refused(&|v| v["sim"]["tv"]["history"][0][1] = 2e9.into()).contains("state.tv.history"));
    let truncated = serde_json::to_string(&good).unwrap();
    assert!(serde_json::from_str::<env::agent::AgentEnvSnapshot>(&truncated[..truncated.len() / 2]).is_err());
    assert!(refused(&|_| {}).is_empty(), "the untouched snapshot restores");

    // The binary form: a foreign, truncated, changed, other-kind or other-version input is refused,
    // saying which.
    use env::agent::{AgentEnvSnapshot, BatchSnapshot};
    let bytes = env.snapshot().to_bytes().unwrap();
    let error = |b: &[u8]| AgentEnvSnapshot::from_bytes(b).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(error(&bytes).is_empty(), "the untouched binary snapshot reads");
    assert!(error(b"not a snapshot at all").contains("header"));
    assert!(error(&bytes[..bytes.len() / 2]).contains("truncated"));
    assert!(error(&[&bytes[..], &[0]].concat()).contains("checksum"));
    // A changed byte of the header's kind and version too is corruption, not another kind or version
    // (a changed version byte might also be a layout without a checksum: the error says both).
    for i in (6..11).chain((11..bytes.len()).step_by(41)) {
        let mut changed = bytes.clone();
        changed[i] ^= 0x10;
        assert!(error(&changed).contains("checksum does not match"), "byte {i}: {}", error(&changed));
    }
    let mut changed_version = bytes.clone();
    changed_version[7] ^= 0x10;
    assert!(error(&changed_version).contains("or one of layout version"), "{}", error(&changed_version));
    // Written so, not corrupted, under a checksum that covers them: bytes after the encoding, and another
    // layout version.
    let resealed = |content: &[u8]| [content, &crc32fast::hash(content).to_le_bytes()].concat();
    let content = &bytes[..bytes.len() - 4];
    assert!(error(&resealed(&[content, &[0]].concat())).contains("after its end"));
    let mut other_version = content.to_vec();
    other_version[7] = other_version[7].wrapping_add(1);
    assert!(error(&resealed(&other_version)).contains("state.version"));
    let batch = BatchSnapshot::from_bytes(&bytes).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(batch.contains("single environment's snapshot, a batch's is needed"), "{batch}");
}

#[test]
fn a_driver_task_on_a_wide_road_restores_with_or_without_an_episode() {
    // Six lanes: a task in lane 3 or above exists only on this road, not on the default one. The
    // meta-action controller's driver is restored with or without an episode.
    let mut config = AgentEnvConfig { action: env::agent::ActionKind::Meta, ..AgentEnvConfig::default() };
    config.sim.road.lane_count = 6;
    let mut env = AgentEnv::new(config).unwrap();
    let seed =
        (0..200).find(|&s| env.reset(Some(s), None).is_ok() && env.simulation().scenario().unwrap().ev_task.lane >= 3);
    assert!(seed.is_some(), "some seed puts the EV in lane 3 or above");
    let mut v = serde_json::to_value(env.snapshot()).unwrap();
    let snapshot: env::agent::AgentEnvSnapshot = serde_json::from_value(v.clone()).unwrap();
    assert!(AgentEnv::restore(&snapshot, DriverRegistry::new()).is_ok());
    // The state of a simulation whose episode did not start (no scenario, no record): its drivers' tasks
    // wait for the next reset.
    v["sim"]["scenario"] = serde_json::Value::Null;
    v["trajectory"] = serde_json::Value::Null;
    let snapshot: env::agent::AgentEnvSnapshot = serde_json::from_value(v).unwrap();
    let restored = AgentEnv::restore(&snapshot, DriverRegistry::new());
    assert!(restored.is_ok(), "{:?}", restored.err());
}

#[test]
fn a_snapshot_of_a_driver_task_off_the_road_is_refused() {
    let mut env = every_driver_env(Role::Ev, DriverKind::Mpc, env::agent::ActionKind::Continuous);
    env.reset(Some(1), None).unwrap();
    let mut v = serde_json::to_value(env.snapshot()).unwrap();
    v["sim"]["tv"]["driver"]["mpc"]["task"]["target_lane"] = 7.into();
    let snapshot: env::agent::AgentEnvSnapshot = serde_json::from_value(v).unwrap();
    let error = AgentEnv::restore(&snapshot, DriverRegistry::new()).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(error.contains("state.task.target_lane"), "{error}");
}

#[test]
fn every_enum_that_crosses_into_python_is_named_as_serde_names_it() {
    for kind in DriverKind::ALL {
        assert_eq!(serde_json::to_value(kind).unwrap(), kind.as_str());
        assert_eq!(kind.as_str().parse::<DriverKind>().unwrap(), kind);
    }
    for role in [Role::Ev, Role::Tv] {
        assert_eq!(serde_json::to_value(role).unwrap(), role.as_str());
    }
    let info: env::agent::InfoLevel = serde_json::from_str("\"minimal\"").unwrap();
    assert_eq!(info, env::agent::InfoLevel::Minimal);
    let mode: AutoresetMode = serde_json::from_str("\"same_step\"").unwrap();
    assert_eq!(mode, AutoresetMode::SameStep);
}

/// A TV driver that keeps its speed and fails at its second decision, registered so that only the first
/// driver built (sub-environment 0's: a batch builds its environments in order) is one.
fn registry_with_one_failing_driver() -> DriverRegistry {
    #[derive(Clone)]
    struct FailsAtSecondCall {
        calls: usize,
        fails: bool,
    }
    impl env::Driver for FailsAtSecondCall {
        fn name(&self) -> &str {
            "fails_at_second_call"
        }
        fn reset(&mut self, _: &env::DrivingTask, _: &env::Road) {
            self.calls = 0;
        }
        fn act(&mut self, _: &env::DriverContext<'_>) -> Result<env::DriverDecision, EnvError> {
            self.calls += 1;
            if self.fails && self.calls == 2 {
                return Err(EnvError::driver("TV", "second call"));
            }
            Ok(env::DriverDecision::input(env::ControlInput::new(0.0, 0.0)))
        }
        fn clone_box(&self) -> Box<dyn env::Driver> {
            Box::new(self.clone())
        }
    }
    let built = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let factory: env::DriverFactory = std::sync::Arc::new(move |_: &env::SimConfig, _: Role| {
        let first = built.fetch_add(1, std::sync::atomic::Ordering::SeqCst) == 0;
        Ok(Box::new(FailsAtSecondCall { calls: 0, fails: first }) as Box<dyn env::Driver>)
    });
    let mut registry = DriverRegistry::new();
    registry.register("flaky", factory).unwrap();
    registry
}

#[test]
fn a_batch_step_that_fails_in_one_environment_is_refused_until_reset() {
    let config = AgentEnvConfig { tv_driver: "flaky".into(), ..AgentEnvConfig::default() };
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let registry = registry_with_one_failing_driver();
            let mut batch = BatchAgentEnv::new(&config, 16, AutoresetMode::NextStep, std::slice::from_ref(&registry)).unwrap();
            batch.reset(Some(&(0..16).collect::<Vec<_>>())).unwrap();
            let actions = vec![[0.0, 0.0]; 16];
            batch.step(&actions).unwrap();
            // The failure names its environment and keeps its kind; every other environment took the step.
            match batch.step(&actions) {
                Err(EnvError::Driver { vehicle, reason, .. }) => {
                    assert!(vehicle.contains("environment 0") && reason.contains("second call"), "{vehicle}: {reason}")
                }
                other => panic!("{other:?}"),
            }
            let steps: Vec<usize> = batch.envs().map(|e| e.simulation().steps_taken()).collect();
            assert_eq!(steps, [1].into_iter().chain([2; 15]).collect::<Vec<_>>());
            // Stepping on would hide that: refused, naming the failure, until a reset; by copies too.
            let refused = |b: &mut BatchAgentEnv| {
                matches!(b.step(&actions), Err(EnvError::State(m)) if m.contains("environment 0 failed") && m.contains("reset"))
            };
            assert!(refused(&mut batch));
            assert!(refused(&mut batch.clone()));
            let restored = BatchAgentEnv::restore(&batch.snapshot(), std::slice::from_ref(&registry));
            assert!(refused(&mut restored.unwrap()));
            batch.reset(None).unwrap();
            batch.step(&actions).unwrap();
        });
    }
}

#[test]
fn an_oracle_against_the_agents_vehicle_is_refused_when_the_environment_is_built() {
    // The TV is the agent's: the EV's oracle would have to simulate a driver the TV does not have.
    let config = AgentEnvConfig { agents: vec![Role::Tv], ev_driver: "oracle_mpc".into(), ..AgentEnvConfig::default() };
    assert!(matches!(
        AgentEnv::new(config),
        Err(EnvError::Config { field, reason }) if field == "ev_driver" && reason.contains("true future")
    ));
    // For the agent's own vehicle, facing a driven one, it is a baseline like any other.
    let mut env = AgentEnv::new(AgentEnvConfig::default()).unwrap();
    env.reset(Some(1), None).unwrap();
    assert!(env.baseline_action(Role::Ev, &"oracle_mpc".into()).unwrap().iter().all(|a| a.is_finite()));
}

/// A constant-velocity predictor whose episode start fails from its `fail_from`-th reset on (counted
/// across its clones).
#[derive(Clone)]
struct ResetFails {
    resets: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    fail_from: usize,
}

impl predictor::TrajectoryPredictor for ResetFails {
    fn name(&self) -> &str {
        "reset_fails"
    }

    fn predict(
        &mut self,
        request: &predictor::PredictionRequest<'_>,
    ) -> Result<Vec<[f64; 2]>, predictor::PredictorError> {
        predictor::ConstantVelocity.predict(request)
    }

    fn reset(&mut self) -> Result<(), predictor::PredictorError> {
        let n = self.resets.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        if n >= self.fail_from {
            return Err(predictor::PredictorError::failed("reset_fails", "lost its calibration"));
        }
        Ok(())
    }

    fn clone_box(&self) -> Box<dyn predictor::TrajectoryPredictor> {
        Box::new(self.clone())
    }
}

#[test]
fn a_baseline_that_fails_to_start_leaves_no_episode_and_a_refused_scenario_keeps_the_one_under_way() {
    let resets = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut registry = DriverRegistry::new();
    let predictor = ResetFails { resets: resets.clone(), fail_from: 2 };
    let factory: env::DriverFactory = std::sync::Arc::new(move |sim: &env::SimConfig, role: Role| {
        Ok(Box::new(env::MpcDriver::named("fragile_mpc", sim.mpc(role), Box::new(predictor.clone()))?)
            as Box<dyn env::Driver>)
    });
    registry.register("fragile_mpc", factory).unwrap();
    let mut env = AgentEnv::with_registry(AgentEnvConfig::default(), registry.clone()).unwrap();
    env.reset(Some(1), None).unwrap();
    env.baseline_action(Role::Ev, &"fragile_mpc".into()).unwrap(); // built mid-episode: reset 1
    env.step(&[[0.0, 0.0]]).unwrap();
    assert!(matches!(env.reset(Some(2), None), Err(EnvError::Driver { .. })), "reset 2 fails");
    assert!(matches!(env.step(&[[0.0, 0.0]]), Err(EnvError::State(_))), "no episode is under way");
    let restored = AgentEnv::restore(&env.snapshot(), registry).unwrap();
    assert!(restored.simulation().scenario().is_none(), "its snapshot holds none either");

    // The paper's scenario on a one-lane road is refused before anything changes.
    let one_lane = AgentEnvConfig {
        sim: env::SimConfig { road: env::Road { lane_count: 1, ..env::Road::default() }, ..env::SimConfig::default() },
        tv_driver: DriverKind::ConstantSpeed.into(),
        ..AgentEnvConfig::default()
    };
    let (mut env, mut twin) = (AgentEnv::new(one_lane.clone()).unwrap(), AgentEnv::new(one_lane).unwrap());
    for e in [&mut env, &mut twin] {
        e.reset(Some(0), None).unwrap();
        e.step(&[[0.1, 0.0]]).unwrap();
    }
    assert!(matches!(env.reset(None, Some(Scenario::paper())), Err(EnvError::Config { .. })));
    assert_eq!(env.step(&[[0.1, 0.0]]).unwrap().observations, twin.step(&[[0.1, 0.0]]).unwrap().observations);
}
