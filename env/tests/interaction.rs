//! The drivers that look at the other vehicle: the reactive TV postpones, aborts and completes its cut-in
//! according to the current gap, and the game drivers' iterated best response converges and is reported.

use env::{
    rollout, rollout_with, ControlInput, DriverKind, DrivingTask, EnvError, LaneChangePhase, Role, Scenario, SimConfig,
    Simulation, Trajectory, VehicleState,
};

/// An EV in the middle lane and a TV in the bottom lane `gap_m` ahead (negative: behind), the TV wishing
/// to change into the EV's lane at once.
fn cut_in(gap_m: f64, ev_speed: f64, tv_speed: f64) -> Scenario {
    Scenario {
        ev_start: VehicleState::new(0.0, 7.875, 0.0, ev_speed),
        tv_start: VehicleState::new(gap_m, 2.625, 0.0, tv_speed),
        ev_task: DrivingTask::keep_lane(1, ev_speed),
        tv_task: DrivingTask {
            lane: 0,
            target_lane: 1,
            lane_change_start_s: 0.0,
            lane_change_duration_s: 4.0,
            reference_speed: tv_speed,
        },
    }
}

/// The reactive TV's lane-change phase at each step, and the phases in order with repeats merged.
fn phases(t: &Trajectory) -> (Vec<LaneChangePhase>, Vec<LaneChangePhase>) {
    let each: Vec<LaneChangePhase> =
        t.tv_mpc.iter().map(|m| m.and_then(|m| m.lane_change).expect("the reactive TV reports its phase")).collect();
    let mut runs = each.clone();
    runs.dedup();
    (each, runs)
}

fn simulation(ev: DriverKind, tv: DriverKind, scenario: Scenario) -> Simulation {
    let mut sim = Simulation::with_drivers(SimConfig::default(), ev, tv).unwrap();
    sim.reset_to(scenario).unwrap();
    sim
}

#[test]
fn beside_an_ev_that_does_not_react_the_reactive_tv_waits_where_the_papers_tv_collides() {
    // Side by side at the same speed, the EV keeping its speed whatever happens.
    let scenario = cut_in(1.0, 20.0, 20.0);
    let paper = rollout(&mut simulation(DriverKind::ConstantSpeed, DriverKind::Mpc, scenario.clone()), 50).unwrap();
    assert!(paper.collision, "the paper's TV merges regardless");
    let reactive = rollout(&mut simulation(DriverKind::ConstantSpeed, DriverKind::ReactiveMpc, scenario), 50).unwrap();
    assert!(!reactive.collision && !reactive.off_road);
    assert_eq!(reactive.len(), 50);
    let largest_y = reactive.tv_states.iter().map(|s| s.y).fold(f64::MIN, f64::max);
    assert!(largest_y < 5.25 - 0.9, "the TV never left its lane (largest y {largest_y} m)");
    assert_eq!(phases(&reactive).1, [LaneChangePhase::Waiting], "it waited at every step");
    // The paper's TV has no decision to report.
    assert!(paper.tv_mpc.iter().all(|m| m.is_some_and(|m| m.lane_change.is_none())));
}

#[test]
fn the_reactive_tv_completes_an_acceptable_cut_in() {
    // 25 m ahead at the same speed: acceptable, so the wish is carried out.
    let t =
        rollout(&mut simulation(DriverKind::GruMpc, DriverKind::ReactiveMpc, cut_in(25.0, 20.0, 20.0)), 50).unwrap();
    assert!(!t.collision && !t.off_road);
    let last = t.tv_states.last().unwrap();
    assert!((last.y - 7.875).abs() < 0.5, "the TV ends in the EV's lane, y {} m", last.y);
    let metrics = env::evaluation::EpisodeMetrics::from_trajectory(&t);
    assert!(metrics.tv_cut_in_acceptable && metrics.tv_cut_in_completed);
    // Begun at once, completed from the step its centre crossed into the target lane.
    let (each, runs) = phases(&t);
    assert_eq!(runs, [LaneChangePhase::Changing, LaneChangePhase::Completed]);
    let completed = each.iter().position(|p| *p == LaneChangePhase::Completed).unwrap();
    assert!(t.tv_states[completed].y > 5.25 && t.tv_states[completed - 1].y <= 5.25);
}

#[test]
fn a_lane_change_planned_for_later_is_not_due_until_its_start() {
    let mut scenario = cut_in(25.0, 20.0, 20.0);
    scenario.tv_task.lane_change_start_s = 2.0;
    let t = rollout(&mut simulation(DriverKind::GruMpc, DriverKind::ReactiveMpc, scenario), 20).unwrap();
    let (each, _) = phases(&t);
    // The decision of step k is taken at k * 0.2 s.
    assert!(each[..10].iter().all(|p| *p == LaneChangePhase::NotDue) && each[10] == LaneChangePhase::Changing);
}

#[test]
fn an_ev_that_speeds_into_the_gap_makes_the_reactive_tv_abort() {
    // Acceptable at first (9 m ahead, same speed); once the TV has moved 0.3 m sideways, the external EV
    // accelerates at its limit into the gap, up to 26 m/s, and passes.
    let mut sim = simulation(DriverKind::External, DriverKind::ReactiveMpc, cut_in(9.0, 20.0, 20.0));
    let mut pushing = false;
    let t = rollout_with(&mut sim, 50, |s| {
        let (ev, tv) = (s.state(Role::Ev), s.state(Role::Tv));
        pushing |= tv.y > 2.625 + 0.3;
        let accel = if pushing && ev.v < 26.0 { 6.0 } else { 0.0 };
        let steer = (-0.04 * (ev.y - 7.875) - 0.8 * ev.psi).clamp(-0.5, 0.5);
        (Some(ControlInput::new(accel, steer)), None)
    })
    .unwrap();
    assert!(pushing, "the TV began its lane change");
    assert!(!t.collision && !t.off_road);
    // Until the EV is past it, the TV's centre stayed clear of the EV's lane (it swings a little over the
    // line while turning back), and it was back at its lane centre when the EV drew level; then it
    // changed lanes behind the EV.
    let overtaking: Vec<(VehicleState, VehicleState)> =
        t.ev_states.iter().copied().zip(t.tv_states.iter().copied()).take_while(|(e, v)| e.x < v.x + 6.0).collect();
    let furthest_y = overtaking.iter().map(|(_, v)| v.y).fold(f64::MIN, f64::max);
    assert!(furthest_y > 2.625 + 0.3 && furthest_y < 6.0, "furthest y {furthest_y} m");
    let level = overtaking.iter().find(|(e, v)| e.x >= v.x).expect("the EV drew level");
    assert!((level.1.y - 2.625).abs() < 0.5, "the TV was back in its lane, y {} m", level.1.y);
    let (ev, tv) = (t.ev_states.last().unwrap(), t.tv_states.last().unwrap());
    assert!(tv.x < ev.x && (tv.y - 7.875).abs() < 0.5, "finally behind the EV in its lane: {tv:?}");
    // The phases tell the same story: under way, given up once, waiting while the EV passes, then again
    // under way and completed.
    use LaneChangePhase::{Aborted, Changing, Completed, Waiting};
    let (each, runs) = phases(&t);
    assert_eq!(runs, [Changing, Aborted, Waiting, Changing, Completed]);
    let aborted = each.iter().position(|p| *p == Aborted).unwrap();
    assert!(t.tv_states[aborted].y > 2.625 + 0.3, "it had begun when it aborted");
}

#[test]
fn two_game_drivers_converge_and_report_it_and_a_clone_continues_identically() {
    let mut sim = simulation(DriverKind::GameMpc, DriverKind::GameMpc, Scenario::paper());
    let mut copy = None;
    let mut converged = 0;
    for k in 0..50 {
        if k == 10 {
            copy = Some(sim.clone());
        }
        let r = sim.step(None, None).unwrap();
        assert!(!r.collision && !r.terminated);
        for stats in [r.ev_mpc.unwrap(), r.tv_mpc.unwrap()] {
            let game = stats.game.expect("game drivers report their iterated best response");
            assert!((1..=5).contains(&game.rounds));
            assert_eq!(game.converged, game.residual_m <= 1e-2);
            converged += usize::from(game.converged);
        }
        assert!(r.ev_prediction_of_tv.is_some_and(|p| p.len() == 10));
    }
    assert!(converged >= 95, "{converged} of 100 driver steps converged");
    // A copy taken at step 10 and stepped 40 times is where the original is.
    let mut copy = copy.unwrap();
    for _ in 10..50 {
        copy.step(None, None).unwrap();
    }
    assert_eq!(copy.state(Role::Ev), sim.state(Role::Ev));
    assert_eq!(copy.state(Role::Tv), sim.state(Role::Tv));
}

#[test]
fn the_interaction_settings_are_validated_by_name_and_presets_are_accepted() {
    let bad = |json: &str| -> String {
        let config: SimConfig = serde_json::from_str(json).unwrap();
        match config.validate() {
            Err(EnvError::Config { field, .. }) => field,
            other => panic!("{json}: {other:?}"),
        }
    };
    assert_eq!(bad(r#"{"game": {"max_rounds": 0}}"#), "game.max_rounds");
    assert_eq!(bad(r#"{"game": {"tolerance_m": -1}}"#), "game.tolerance_m");
    assert_eq!(bad(r#"{"reactive": {"politeness": -0.5}}"#), "reactive.politeness");
    assert_eq!(
        bad(r#"{"reactive": {"safety": {"max_imposed_braking_m_s2": 0}}}"#),
        "reactive.safety.max_imposed_braking_m_s2"
    );
    assert_eq!(bad(r#"{"reactive": {"mpc": {"horizon": 0}}}"#), "reactive.mpc.horizon");
    let presets: SimConfig =
        serde_json::from_str(r#"{"reactive": {"mpc": "paper"}, "game": {"tv_mpc": "comfort"}}"#).unwrap();
    assert_eq!(presets.reactive.mpc, env::MpcConfig::paper());
    assert_eq!(presets.game.tv_mpc, env::MpcConfig::comfort());
    assert!(presets.validate().is_ok());
}
