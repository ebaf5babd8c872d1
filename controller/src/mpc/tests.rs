//! Tests of the MPC call's own logic with an injected backend: what a failed SQP pass leaves as the answer.

use super::*;
use crate::qp::{ClarabelQp, QpBackend, WarmStart};

/// clarabel that fails from its `fail_from`-th solve on (counting from 0).
struct FailingAfter {
    inner: ClarabelQp,
    calls: usize,
    fail_from: usize,
}

impl QpBackend for FailingAfter {
    fn solve(&mut self, problem: &MpcProblem<'_>, warm_start: WarmStart) -> Result<QpOutcome, ControllerError> {
        self.calls += 1;
        let outcome = self.inner.solve(problem, warm_start)?;
        Ok(if self.calls > self.fail_from {
            QpOutcome { convergence: QpConvergence::Failed, status: "Injected", ..outcome }
        } else {
            outcome
        })
    }
    fn inputs(&self) -> &[[f64; 2]] {
        self.inner.inputs()
    }
    fn try_clone(&self) -> Option<Box<dyn QpBackend>> {
        None
    }
}

#[test]
fn a_failed_sqp_pass_keeps_the_last_solved_pass() {
    let mut config = MpcConfig::default();
    config.solver.backend = QpBackendKind::Clarabel;
    config.safety.sqp_iterations = 2;
    let ev = VehicleState::new(28.0, 7.875, 0.0, 20.0);
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [36.0 + 3.6 * k as f64, (2.625 + 0.8 * k as f64).min(7.875)]).collect();
    let request = MpcRequest::new(ev, 7.875, 20.0).with_tv_positions(&tv);
    // Reference: the same MPC stopped after two passes.
    let mut two_passes = config.clone();
    two_passes.safety.sqp_iterations = 1;
    let expected = Mpc::new(two_passes).unwrap().solve(&request).unwrap();

    let mut mpc = Mpc::new(config.clone()).unwrap();
    let failing = FailingAfter { inner: ClarabelQp::new(&config, true), calls: 0, fail_from: 2 };
    mpc.solvers[1] = Some(QpSolvers::with_primary(Box::new(failing), QpBackendKind::Clarabel));
    let solution = mpc.solve(&request).unwrap();
    assert_eq!(solution.status, MpcStatus::Solved, "the third pass failed, the second stands");
    assert_eq!(solution.inputs, expected.inputs);
    assert_eq!(solution.linearization_points, expected.linearization_points);
    assert_eq!(solution.solver_status, "Solved");
}

#[test]
fn a_restored_plan_with_a_state_no_number_holds_is_refused() {
    // JSON cannot write one; a binary snapshot resealed after an edit could.
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    mpc.solve(&MpcRequest::new(VehicleState::new(28.0, 7.875, 0.0, 20.0), 7.875, 20.0)).unwrap();
    let mut state = mpc.state();
    let plan = state.previous_plan.as_mut().unwrap();
    plan.states[2].psi = f64::NAN;
    match Mpc::new(MpcConfig::default()).unwrap().set_state(&state) {
        Err(ControllerError::InvalidState { field, .. }) => assert_eq!(field, "previous_plan.states"),
        other => panic!("{other:?}"),
    }
}
