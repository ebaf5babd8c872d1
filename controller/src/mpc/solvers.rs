//! The QP backends of one problem shape: the configured one, and clarabel standing in when it fails.

use crate::config::MpcConfig;
use crate::error::ControllerError;
use crate::qp::{
    BackendWarmState, ClarabelQp, CondensedQp, MpcProblem, QpBackend, QpBackendKind, QpConvergence, QpOutcome,
    WarmStart,
};

/// What [`QpSolvers`] carries from one call to the next: whether the primary backend's last solve
/// succeeded, and its warm start.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SolverState {
    primary_warm: bool,
    warm: Option<BackendWarmState>,
}

/// The configured backend of one problem shape and clarabel, built the first time it must stand in.
pub(super) struct QpSolvers {
    primary: Box<dyn QpBackend>,
    primary_kind: QpBackendKind,
    reference: Option<Box<dyn QpBackend>>,
    /// Whether the primary backend's last solve succeeded, so its solution can warm-start the next one.
    primary_warm: bool,
}

impl QpSolvers {
    pub(super) fn new(config: &MpcConfig, with_safety: bool) -> Self {
        let kind = config.solver.backend;
        Self::with_primary(build_backend(kind, config, with_safety), kind)
    }

    /// `primary` (of kind `kind`) as the configured backend, not yet warm.
    pub(super) fn with_primary(primary: Box<dyn QpBackend>, kind: QpBackendKind) -> Self {
        Self { primary, primary_kind: kind, reference: None, primary_warm: false }
    }

    /// Solves with the primary backend, then with clarabel if the primary did not converge. Returns the
    /// outcome, the backend whose inputs are valid and whether clarabel was asked.
    pub(super) fn solve(
        &mut self,
        config: &MpcConfig,
        problem: &MpcProblem<'_>,
        same_step: bool,
    ) -> Result<(QpOutcome, QpBackendKind, bool), ControllerError> {
        let warm = match (self.primary_warm, same_step) {
            (false, _) => WarmStart::Cold,
            (true, false) => WarmStart::ShiftedByOneStep,
            (true, true) => WarmStart::SameStep,
        };
        let outcome = self.primary.solve(problem, warm)?;
        self.primary_warm = outcome.convergence != QpConvergence::Failed;
        if self.primary_warm || self.primary_kind == QpBackendKind::Clarabel {
            return Ok((outcome, self.primary_kind, false));
        }
        let with_safety = problem.safety.is_some();
        let reference =
            self.reference.get_or_insert_with(|| build_backend(QpBackendKind::Clarabel, config, with_safety));
        let fallback = reference.solve(problem, WarmStart::Cold)?;
        let iterations = outcome.iterations + fallback.iterations;
        Ok((
            QpOutcome { iterations, interior_point: outcome.interior_point, ..fallback },
            QpBackendKind::Clarabel,
            true,
        ))
    }

    pub(super) fn inputs(&self, kind: QpBackendKind) -> &[[f64; 2]] {
        match (&self.reference, kind == self.primary_kind) {
            (Some(reference), false) => reference.inputs(),
            _ => self.primary.inputs(),
        }
    }

    /// Forgets the warm start and drops clarabel, keeping the condensed backend's buffers ([`super::Mpc::reset`]);
    /// false if the primary backend is clarabel, which must be rebuilt instead.
    pub(super) fn restart(&mut self) -> bool {
        if self.primary_kind != QpBackendKind::Condensed {
            return false;
        }
        self.primary_warm = false;
        self.reference = None;
        true
    }

    pub(super) fn state(&self) -> SolverState {
        SolverState { primary_warm: self.primary_warm, warm: self.primary.warm_state() }
    }

    /// Solvers of `config`'s shape in `state` (clarabel, should it have to stand in, is built afresh).
    pub(super) fn from_state(
        config: &MpcConfig,
        with_safety: bool,
        state: &SolverState,
    ) -> Result<Self, ControllerError> {
        let mut solvers = Self::new(config, with_safety);
        solvers.primary.set_warm_state(state.warm.as_ref())?;
        solvers.primary_warm = state.primary_warm;
        Ok(solvers)
    }

    /// A copy that continues like `self` where the backend allows it, else one that starts cold.
    pub(super) fn clone_for(&self, config: &MpcConfig, with_safety: bool) -> Self {
        match self.primary.try_clone() {
            Some(primary) => {
                Self { primary, primary_kind: self.primary_kind, reference: None, primary_warm: self.primary_warm }
            }
            None => Self::new(config, with_safety),
        }
    }
}

fn build_backend(kind: QpBackendKind, config: &MpcConfig, with_safety: bool) -> Box<dyn QpBackend> {
    match kind {
        QpBackendKind::Condensed => Box::new(CondensedQp::new(config, with_safety)),
        QpBackendKind::Clarabel => Box::new(ClarabelQp::new(config, with_safety)),
    }
}
