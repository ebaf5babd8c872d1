//! Tests of the condensed backend's internals: its condensing against the MPC objective and a fresh
//! assembly, the dual active-set method from any warm start, through a dependent constraint, with a kept
//! factor against a fresh solver, the rows' values, and the KKT check. (The optimum itself is compared with clarabel and a
//! brute-force enumeration in `kkt_tests`.)

use super::*;
use crate::qp::dense::dot;
use crate::safety::SafetyEllipse;
use crate::{DiscreteLinearModel, VehicleState};
use active_set::{BoundState, RowState};
use rand::{Rng, SeedableRng};

/// `1/2 u'Hu + f'u + sum phi_r` of the condensed data (without the constant).
fn condensed_cost(data: &CondensedData, u: &[f64]) -> f64 {
    let n = data.n;
    let mut cost = 0.0;
    for i in 0..n {
        cost += data.gradient[i] * u[i];
        for j in 0..n {
            cost += 0.5 * u[i] * data.hessian[j * n + i] * u[j];
        }
    }
    for r in 0..data.n_rows() {
        let v: f64 = (0..n).map(|i| data.row(r)[i] * u[i]).sum::<f64>() + data.row_offset[r];
        let d = crate::qp::soft_violation(v, data.row_lower[r], data.row_upper[r]);
        cost += data.penalty_linear[r] * d + data.penalty_quadratic[r] * d * d;
    }
    cost
}

/// `f` of a comfort-preset problem with safety rows (those of steps 1..=10 tangent to a TV ahead) and
/// its condensed data.
fn with_safety_problem<R>(f: impl FnOnce(&MpcProblem<'_>, CondensedData) -> R) -> R {
    let config = MpcConfig::comfort();
    let state = VehicleState::new(3.0, 6.0, 0.1, 22.0);
    let xi0 = state.to_vector();
    let model = DiscreteLinearModel::around(&config.vehicle, &xi0, config.sampling_time_s());
    let ellipse = SafetyEllipse::default();
    let planes: Vec<_> = (1..=10)
        .map(|k| ellipse.tangent_half_plane([3.0 + 4.0 * k as f64, 6.0], [12.0 + 3.0 * k as f64, 4.0]))
        .collect();
    let problem = MpcProblem {
        config: &config,
        model: &model,
        xi0,
        y_ref: 7.875,
        v_ref: 20.0,
        previous_input: [0.5, -0.02],
        steer_bound: 0.3,
        safety: Some(&planes),
    };
    let mut data = CondensedData::new(10, true);
    data.assemble(&problem);
    f(&problem, data)
}

#[test]
fn condensed_cost_equals_the_mpc_objective_up_to_a_constant() {
    with_safety_problem(|problem, data| {
        let mut offset = None;
        for trial in 0..5 {
            let u: Vec<f64> = (0..20).map(|i| ((i * 7 + trial * 13) % 11) as f64 / 5.0 - 1.0).collect();
            let pairs: Vec<[f64; 2]> = u.chunks(2).map(|c| [c[0], c[1]]).collect();
            let full = problem.evaluate(&pairs).objective;
            let difference = full - condensed_cost(&data, &u);
            let first = *offset.get_or_insert(difference);
            assert!((difference - first).abs() < 1e-8 * full.abs().max(1.0), "trial {trial}: {difference} vs {first}");
        }
    });
}

#[test]
fn a_pass_with_new_half_planes_condenses_like_a_fresh_buffer() {
    with_safety_problem(|problem, mut data| {
        let ellipse = SafetyEllipse::default();
        let planes: Vec<_> = (1..=10)
            .map(|k| ellipse.tangent_half_plane([3.0 + 3.5 * k as f64, 5.0], [10.0 + 2.5 * k as f64, 3.0]))
            .collect();
        let next_pass = MpcProblem { safety: Some(&planes), ..*problem };
        let next_call = MpcProblem { y_ref: 2.625, ..next_pass };
        for changed in [next_pass, next_call] {
            data.assemble(&changed);
            let mut fresh = CondensedData::new(10, true);
            fresh.assemble(&changed);
            assert!(data == fresh, "reused data differs from a fresh assembly");
        }
    });
}

#[test]
fn row_values_are_each_rows_dot() {
    with_safety_problem(|_, data| {
        let u: Vec<f64> = (0..data.n).map(|i| ((i * 7 + 3) % 11) as f64 / 5.0 - 1.0).collect();
        let mut values = vec![f64::NAN; data.n_rows()];
        data.row_values(&u, &mut values);
        for (r, value) in values.iter().enumerate() {
            let expected = dot(data.row(r), &u, data.row_len[r]);
            // Equal as numbers (an exact zero may differ in sign), and bit for bit otherwise.
            assert!(*value == expected && (expected == 0.0 || value.to_bits() == expected.to_bits()), "row {r}");
        }
    });
}

/// A cold dual solve of `data`: its inputs and active set.
fn cold_solve(data: &CondensedData) -> (Vec<f64>, ActiveSet) {
    let (n, m) = (data.n, data.n_rows());
    let mut solver = DualActiveSet::new(n, m);
    let mut guess = ActiveSet::new(n, m);
    let (accepted, iterations) = solver.solve(data, &mut guess, 200, 1e-9);
    assert!(accepted, "a cold solve ends in an accepted optimum ({iterations} iterations)");
    (solver.solution().to_vec(), guess)
}

#[test]
fn the_dual_method_reaches_the_same_optimum_from_any_warm_start() {
    let mut data = with_safety_problem(|_, data| data);
    let (n, m) = (data.n, data.n_rows());
    // The half-planes moved 0.5 m into the free optimum's path and their penalties lowered, so safety
    // rows bind, some beyond their bounds.
    let (free_optimum, _) = cold_solve(&data);
    for r in data.first_safety_row()..m {
        data.row_lower[r] = dot(data.row(r), &free_optimum, data.row_len[r]) + data.row_offset[r] + 0.5;
        data.penalty_linear[r] = 5.0;
        data.penalty_quadratic[r] = 20.0;
    }
    let (optimum, active) = cold_solve(&data);
    let binding = |state: RowState| active.rows.iter().filter(|&&r| r == state).count();
    assert!(binding(RowState::AtLower) > 0 && binding(RowState::BelowLower) > 0, "{active:?}");
    let row_states = [RowState::Free, RowState::AtUpper, RowState::AtLower, RowState::AboveUpper, RowState::BelowLower];
    let bound_states = [BoundState::Free, BoundState::AtUpper, BoundState::AtLower];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for trial in 0..200 {
        // Mostly wrong guesses: every element drawn at random, some near the optimum's.
        let mut guess = ActiveSet::new(n, m);
        for (state, &best) in guess.rows.iter_mut().zip(&active.rows) {
            *state = if rng.random_bool(0.5) { best } else { row_states[rng.random_range(0..5)] };
        }
        for (state, &best) in guess.inputs.iter_mut().zip(&active.inputs) {
            *state = if rng.random_bool(0.5) { best } else { bound_states[rng.random_range(0..3)] };
        }
        let mut solver = DualActiveSet::new(n, m);
        let (accepted, iterations) = solver.solve(&data, &mut guess, 200, 1e-9);
        assert!(accepted, "trial {trial}: not accepted after {iterations} iterations");
        for (a, b) in solver.solution().iter().zip(&optimum) {
            assert!((a - b).abs() < 1e-7 * (1.0 + b.abs()), "trial {trial}: {a} vs {b}");
        }
    }
    // From its own active set the method needs a single iteration.
    let mut guess = active.clone();
    assert_eq!(DualActiveSet::new(n, m).solve(&data, &mut guess, 200, 1e-9), (true, 1));
}

#[test]
fn a_constraint_dependent_on_the_working_set_joins_by_freeing_one() {
    // min 1/2 |u|^2 - 10 (u0 + u1) s.t. u <= 1 and the soft row u0 + u1 <= 1.5 (penalties large enough to
    // hold it): the optimum is u = (0.75, 0.75) with the row's multiplier 9.25 and both bounds free.
    let mut data = CondensedData::new(1, false);
    data.hessian.copy_from_slice(&[1.0, 0.0, 0.0, 1.0]);
    data.gradient.copy_from_slice(&[-10.0, -10.0]);
    data.lower.fill(-1.0);
    data.upper.fill(1.0);
    data.rows.fill(0.0);
    data.rows[..2].copy_from_slice(&[1.0, 1.0]);
    data.row_len.copy_from_slice(&[2, 0, 0]);
    data.row_offset.fill(0.0);
    data.row_lower.fill(f64::NEG_INFINITY);
    data.row_upper.copy_from_slice(&[1.5, f64::INFINITY, f64::INFINITY]);
    data.penalty_linear.fill(1e4);
    data.penalty_quadratic.fill(1e4);
    data.base = Some(BaseKey { xi0: [0.0; 4], y_ref: 0.0, v_ref: 0.0, previous_input: [0.0; 2], steer_bound: 1.0 });
    // Started with both upper bounds in the working set, the row is their sum: it can join only once the
    // dual has moved along the singular direction until a bound's multiplier reached zero.
    let mut guess = ActiveSet::new(2, 3);
    guess.inputs.fill(BoundState::AtUpper);
    let mut solver = DualActiveSet::new(2, 3);
    let (accepted, iterations) = solver.solve(&data, &mut guess, 20, 1e-9);
    assert!(accepted && iterations > 1, "accepted {accepted} after {iterations}");
    for u in solver.solution() {
        assert!((u - 0.75).abs() < 1e-12, "{u}");
    }
    assert_eq!(guess.rows[0], RowState::AtUpper);
    assert_eq!(guess.inputs, [BoundState::Free; 2]);
    // With a linear penalty below the multiplier the row needs, it goes beyond its bound instead:
    // stationarity u - 10 + (l + 2q s) = 0 with s = 2u - 1.5, so u = (10 - l + 3q) / (1 + 4q).
    data.penalty_linear[0] = 2.0;
    data.penalty_quadratic[0] = 10.0;
    let (u, active) = cold_solve(&data);
    let expected = (10.0 - 2.0 + 30.0) / 41.0;
    assert!(expected < 1.0 && 2.0 * expected > 1.5);
    for u in u {
        assert!((u - expected).abs() < 1e-12, "{u} vs {expected}");
    }
    assert_eq!(active.rows[0], RowState::AboveUpper);
}

#[test]
fn a_solver_that_kept_its_factor_solves_a_new_pass_like_a_fresh_one() {
    with_safety_problem(|problem, mut data| {
        let (n, m) = (data.n, data.n_rows());
        let mut kept = DualActiveSet::new(n, m);
        let mut guess = ActiveSet::new(n, m);
        assert!(kept.solve(&data, &mut guess, 200, 1e-9).0);
        // The next SQP pass: new half-planes, the same base (the factor and base projections are kept).
        let ellipse = SafetyEllipse::default();
        let planes: Vec<_> = (1..=10)
            .map(|k| ellipse.tangent_half_plane([3.0 + 3.5 * k as f64, 5.0], [10.0 + 2.5 * k as f64, 3.0]))
            .collect();
        for changed in [MpcProblem { safety: Some(&planes), ..*problem }, MpcProblem { y_ref: 2.625, ..*problem }] {
            data.assemble(&changed);
            let mut same_guess = guess.clone();
            let reused = kept.solve(&data, &mut guess, 200, 1e-9);
            let mut fresh = DualActiveSet::new(n, m);
            assert_eq!(reused, fresh.solve(&data, &mut same_guess, 200, 1e-9));
            assert_eq!(kept.solution(), fresh.solution(), "bit for bit");
            assert_eq!(guess, same_guess);
        }
    });
}

#[test]
fn the_kkt_check_refuses_a_non_finite_free_row_and_invalid_bounds() {
    let data = with_safety_problem(|_, data| data);
    let (n, m) = (data.n, data.n_rows());
    let (_, active) = cold_solve(&data);
    // A NaN in a row the optimum leaves free, or a bound that is NaN or infinite the wrong way round,
    // fails no sign or bound comparison of the iteration (the row is simply never violated); the check
    // refuses each.
    let free = active.rows.iter().position(|r| *r == RowState::Free).expect("a free row");
    let poisonings: [fn(&mut CondensedData, usize); 5] = [
        |d, r| d.row_offset[r] = f64::NAN,
        |d, r| d.row_lower[r] = f64::NAN,
        |d, r| d.row_upper[r] = f64::NEG_INFINITY,
        |d, r| d.row_lower[r] = f64::INFINITY,
        |d, _| d.upper[3] = f64::NAN,
    ];
    for (case, poison) in poisonings.iter().enumerate() {
        let mut poisoned = data.clone();
        poison(&mut poisoned, free);
        let mut guess = active.clone();
        let (accepted, _) = DualActiveSet::new(n, m).solve(&poisoned, &mut guess, 200, 1e-9);
        assert!(!accepted, "case {case}");
    }
}
