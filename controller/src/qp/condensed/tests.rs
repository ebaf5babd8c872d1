//! Tests of the condensed backend's internals: its condensing against the MPC objective and a fresh assembly,
//! the active-set rounds against a fresh solver, and the KKT check.

use super::*;
use crate::safety::SafetyEllipse;
use crate::{DiscreteLinearModel, VehicleState};
use active_set::RowState;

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
    let model = DiscreteLinearModel::around(&config.vehicle, &xi0, config.dt);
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
fn rounds_that_reuse_the_factor_solve_exactly_what_a_fresh_solver_solves() {
    let data = with_safety_problem(|_, data| data);
    let (n, m) = (data.n, data.n_rows());
    // From a guess with every acceleration at its lower bound the exchanges take several rounds, each
    // releasing an input: the rows beyond a bound stay the same, so every round after the first reuses
    // the factor.
    let mut solver = ActiveSetSolver::new(n, m);
    let mut guess = ActiveSet::new(n, m);
    for i in (0..n).step_by(2) {
        guess.inputs[i] = active_set::BoundState::AtLower;
    }
    let (verified, solves) = solver.iterate(&data, &mut guess, 100, 1e-9);
    assert!(verified && solves > 2, "verified {verified}, {solves} solves");
    let mut fresh = ActiveSetSolver::new(n, m);
    let mut same_guess = guess.clone();
    assert_eq!(fresh.iterate(&data, &mut same_guess, 1, 1e-9), (true, 1));
    assert_eq!(solver.solution(), fresh.solution(), "bit for bit");
    // A new problem in the same solver is factored anew, not solved on the old factor.
    let mut other = data.clone();
    other.gradient.iter_mut().for_each(|g| *g += 0.5);
    let (mut reused, mut cold) = (ActiveSetSolver::new(n, m), ActiveSetSolver::new(n, m));
    let (mut g1, mut g2) = (guess.clone(), guess.clone());
    reused.iterate(&data, &mut g1, 50, 1e-9);
    let first = reused.iterate(&other, &mut g1, 50, 1e-9);
    let second = cold.iterate(&other, &mut g2, 50, 1e-9);
    assert_eq!(first, second);
    assert_eq!(reused.solution(), cold.solution());
}

#[test]
fn the_kkt_check_verifies_a_true_optimum_and_refuses_a_non_finite_free_row() {
    let data = with_safety_problem(|_, data| data);
    let (n, m) = (data.n, data.n_rows());
    let mut solver = ActiveSetSolver::new(n, m);
    let mut guess = ActiveSet::new(n, m);
    let (verified, _) = solver.iterate(&data, &mut guess, 50, 1e-9);
    assert!(verified, "the exchanges find the optimum of this problem");
    // A NaN in a row the optimum leaves free fails no sign or bound comparison; the check refuses it.
    let free = guess.rows.iter().position(|r| *r == RowState::Free).expect("a free row");
    let mut poisoned = data.clone();
    poisoned.row_offset[free] = f64::NAN;
    let mut same_guess = guess.clone();
    let (verified, solves) = solver.iterate(&poisoned, &mut same_guess, 50, 1e-9);
    assert!(!verified && solves == 1, "refused at the first check, not exchanged");
}
