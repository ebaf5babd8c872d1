//! The condensed backend against clarabel at tight tolerances, on random requests across the whole
//! problem space (states at and beyond the bounds, TVs ahead, behind, beside and cutting in, every preset
//! and linearisation mode, SQP passes, with and without previous input), and in closed loop, where the
//! warm start is exercised.

use controller::{
    ControlInput, LinearizationMode, Mpc, MpcConfig, MpcRequest, MpcSolution, MpcStatus, QpBackendKind, SolverConfig,
    VehicleState,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random config: one of the presets, a random linearisation mode and SQP pass count.
fn random_config(rng: &mut ChaCha8Rng) -> MpcConfig {
    let names: Vec<&str> = MpcConfig::preset_names().collect();
    let name = names[rng.random_range(0..names.len())];
    let mut config = MpcConfig::preset(name).unwrap();
    config.safety.linearization =
        [LinearizationMode::ConstantSpeed, LinearizationMode::PreviousPlan, LinearizationMode::CarFollowing]
            [rng.random_range(0..3)];
    config.safety.sqp_iterations = if rng.random_bool(0.2) { rng.random_range(1..3) } else { 0 };
    config
}

/// A random request: EV anywhere on (or slightly off) the road, TV ahead, behind, beside or cutting in.
struct RandomRequest {
    state: VehicleState,
    y_ref: f64,
    v_ref: f64,
    tv: Option<Vec<[f64; 2]>>,
    previous_input: Option<ControlInput>,
}

fn random_request(rng: &mut ChaCha8Rng) -> RandomRequest {
    let v = if rng.random_bool(0.05) { rng.random_range(60.0..80.0) } else { rng.random_range(0.0..40.0) };
    let state =
        VehicleState::new(0.0, rng.random_range(-1.0..16.5), rng.random_range(-0.6..0.6) * rng.random::<f64>(), v);
    let y_ref = [2.625, 7.875, 13.125][rng.random_range(0..3)];
    let v_ref = rng.random_range(10.0..30.0);
    let tv = rng.random_bool(0.75).then(|| {
        let (x0, y0) = (rng.random_range(-25.0..40.0), rng.random_range(1.0..14.5));
        let (vx, vy) =
            (rng.random_range(5.0..35.0), if rng.random_bool(0.4) { rng.random_range(-4.0..4.0) } else { 0.0 });
        (1..=10).map(|k| [x0 + 0.2 * k as f64 * vx, (y0 + 0.2 * k as f64 * vy).clamp(1.0, 14.75)]).collect()
    });
    let previous_input =
        rng.random_bool(0.5).then(|| ControlInput::new(rng.random_range(-9.0..6.0), rng.random_range(-0.52..0.52)));
    RandomRequest { state, y_ref, v_ref, tv, previous_input }
}

fn solve(mpc: &mut Mpc, r: &RandomRequest) -> MpcSolution {
    let mut request = MpcRequest::new(r.state, r.y_ref, r.v_ref);
    if let Some(tv) = &r.tv {
        request = request.with_tv_positions(tv);
    }
    if let Some(u) = r.previous_input {
        request = request.with_previous_input(u);
    }
    mpc.solve(&request).unwrap()
}

fn with_backend(mut config: MpcConfig, backend: QpBackendKind) -> MpcConfig {
    config.solver = if backend == QpBackendKind::Clarabel { SolverConfig::tight() } else { SolverConfig::default() };
    config
}

/// clarabel's solution of `r` at the tightest of 1e-15 .. 1e-12 (gap and feasibility tolerances) it
/// reaches, and that tolerance; `None` where it solves at none (an infeasible request). Its gap tolerance
/// is relative: on a request far beyond the state bounds, whose objective is large, a loose one stops
/// short of the optimum by more than the inputs' tolerance (docs/architecture.md).
fn reference_solution(config: &MpcConfig, r: &RandomRequest) -> Option<(MpcSolution, f64)> {
    [1e-15, 1e-14, 1e-13, 1e-12].into_iter().find_map(|tol| {
        let solver =
            SolverConfig { tol_gap_abs: tol, tol_gap_rel: tol, tol_feas: tol, max_iter: 1000, ..SolverConfig::tight() };
        let solution = solve(&mut Mpc::new(MpcConfig { solver, ..config.clone() }).unwrap(), r);
        (solution.status == MpcStatus::Solved).then_some((solution, tol))
    })
}

fn max_input_difference(a: &MpcSolution, b: &MpcSolution) -> f64 {
    a.inputs
        .iter()
        .zip(&b.inputs)
        .map(|(x, y)| (x.accel - y.accel).abs().max((x.steer - y.steer).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn condensed_backend_matches_tight_clarabel_on_random_requests() {
    // Two seed ranges: 2024 is the set the backend was tuned on, 31337 a held-out one.
    for (seed, cases) in [(2024, 10_000), (31337, 4_000)] {
        compare_on_random_requests(seed, cases);
    }
}

fn compare_on_random_requests(seed: u64, cases: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut worst_u, mut worst_objective, mut stand_ins) = (0.0f64, 0.0f64, 0);
    // How many references each tolerance gave, 1e-15 first; requests without one.
    let (mut by_tolerance, mut unsolved) = ([0; 4], 0);
    for case in 0..cases {
        let config = random_config(&mut rng);
        let request = random_request(&mut rng);
        let fast = solve(&mut Mpc::new(with_backend(config.clone(), QpBackendKind::Condensed)).unwrap(), &request);
        let Some((reference, tol)) = reference_solution(&config, &request) else {
            unsolved += 1;
            continue;
        };
        by_tolerance[(tol.log10() + 15.0).round() as usize] += 1;
        assert!(!fast.status.is_fallback(), "case {case}: no plan where clarabel solved ({})", fast.solver_status);
        let du = max_input_difference(&fast, &reference);
        let dobj = (fast.objective - reference.objective).abs() / (1.0 + reference.objective.abs());
        if fast.backend == QpBackendKind::Clarabel {
            // A degenerate optimum the condensed backend could not verify: clarabel at its default
            // tolerances stood in (known to differ from a tight solve by up to ~1.5e-3).
            stand_ins += 1;
            assert!(fast.clarabel_stand_ins >= 1, "case {case}: clarabel plan without a stand-in");
            continue;
        }
        worst_u = worst_u.max(du);
        worst_objective = worst_objective.max(dobj);
        assert!(du < 1e-5, "case {case}: inputs differ by {du} ({:?} vs {:?})", fast.inputs[0], reference.inputs[0]);
        assert!(dobj < 1e-6, "case {case}: objectives {} vs {}", fast.objective, reference.objective);
    }
    eprintln!("seed {seed}, {cases} cases: worst input difference {worst_u:.2e}, worst relative objective difference {worst_objective:.2e}, clarabel stand-ins {stand_ins}, references at 1e-15 / 1e-14 / 1e-13 / 1e-12 {by_tolerance:?}, none {unsolved}");
    assert!(stand_ins < cases / 100, "{stand_ins} stand-ins");
    // The comparison covers the space: few requests lack a reference, most have the tightest.
    assert!(unsolved < cases / 50 && by_tolerance[0] > cases / 2, "{by_tolerance:?}, {unsolved} without");
}

/// A closed-loop sequence: the EV-MPC's own plan applied, a TV cutting in from the right lane. Returns
/// the solutions and tight clarabel's solutions of the same requests.
fn closed_loop(config: MpcConfig, steps: usize) -> (Vec<MpcSolution>, Vec<MpcSolution>) {
    let mut reference = Mpc::new(with_backend(config.clone(), QpBackendKind::Clarabel)).unwrap();
    let mut mpc = Mpc::new(config).unwrap();
    let mut ev = VehicleState::new(0.0, 7.875, 0.0, 22.0);
    let mut previous = ControlInput::ZERO;
    let (mut solutions, mut references) = (Vec::new(), Vec::new());
    for step in 0..steps {
        let t0 = step as f64 * 0.2;
        let tv: Vec<[f64; 2]> = (1..=10)
            .map(|k| {
                let t = t0 + 0.2 * k as f64;
                [14.0 + 18.0 * t, 2.625 + 5.25 * ((t - 0.6) / 1.2).clamp(0.0, 1.0)]
            })
            .collect();
        let request = MpcRequest::new(ev, 7.875, 20.0).with_tv_positions(&tv).with_previous_input(previous);
        let solution = mpc.solve(&request).unwrap();
        references.push(reference.solve(&request).unwrap());
        ev = solution.states[1];
        previous = solution.first_input();
        solutions.push(solution);
    }
    (solutions, references)
}

#[test]
fn warm_started_closed_loop_equals_cold_solves_and_clarabel() {
    for name in MpcConfig::preset_names() {
        let config = MpcConfig::preset(name).unwrap();
        let (warm, reference) = closed_loop(config.clone(), 30);
        let mut cold_config = config.clone();
        cold_config.solver.condensed.warm_start = false;
        let (cold, _) = closed_loop(cold_config, 30);
        let braking = warm.iter().filter(|s| s.first_input().accel < -1.0).count();
        assert!(braking > 0, "{name}: the cut-in never makes the EV brake");
        for (step, ((w, c), r)) in warm.iter().zip(&cold).zip(&reference).enumerate() {
            assert_eq!(w.backend, QpBackendKind::Condensed, "{name} step {step}: {}", w.solver_status);
            assert!(max_input_difference(w, c) < 1e-9, "{name} step {step}: warm and cold differ");
            let d = max_input_difference(w, r);
            assert!(d < 1e-4, "{name} step {step}: condensed and clarabel differ by {d}");
        }
        // A cold start is cheap where few constraints are active (here both need about two iterations
        // per step); the warm start must never cost more. Where it saves solves
        // (closed-loop episodes with many safety rows active): env/tests/simulation.rs.
        let warm_iterations: u32 = warm.iter().map(|s| s.iterations).sum();
        let cold_iterations: u32 = cold.iter().map(|s| s.iterations).sum();
        assert!(
            warm_iterations <= cold_iterations,
            "{name}: warm start costs more ({warm_iterations} vs {cold_iterations})"
        );
        eprintln!("{name}: {warm_iterations} iterations warm, {cold_iterations} cold over 30 steps");
    }
}
