//! The MPC's quadratic program (paper eq. 2 with soft bounds and the convexified safety constraint of
//! eq. 3), stated once in [`MpcProblem`], and the backends that solve it behind [`QpBackend`]:
//!
//! - [`ClarabelQp`]: clarabel's interior point on the sparse form (states kept as variables), the
//!   reference solver;
//! - [`CondensedQp`]: the structure-exploiting backend: states eliminated (20 inputs for `N = 10`), a
//!   warm-started dual active-set method (Goldfarb-Idnani as in DAQP) whose result is accepted only
//!   once the KKT conditions hold, and a Mehrotra interior point on the dense condensed problem when it
//!   does not end in an accepted optimum.
//!
//! Both read the same [`MpcProblem`] and report only the inputs; the states, slacks and objective of a
//! plan are derived from the inputs in one place ([`MpcProblem::rollout`], [`MpcProblem::objective`]), so
//! the backends cannot disagree on what a plan means.

mod clarabel_backend;
mod condensed;
mod dense;
mod sparse;

use nalgebra::{Vector2, Vector4};
use serde::{Deserialize, Serialize};

pub(crate) use clarabel_backend::ClarabelQp;
pub(crate) use condensed::CondensedQp;
pub use condensed::CondensedSettings;

use crate::config::{MpcConfig, SlackPenalty};
use crate::error::ControllerError;
use crate::linear_model::DiscreteLinearModel;
use crate::model::{ControlInput, VehicleState};
use crate::safety::HalfPlane;

/// State components with soft bounds, as indices into `(x, y, psi, v)`.
pub(crate) const BOUNDED_STATES: [usize; 3] = [1, 2, 3];

/// Which QP backend an MPC uses (`MpcConfig.solver.backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpBackendKind {
    /// The condensed dense backend ([`CondensedSettings`]); falls back to
    /// clarabel for a problem it does not solve.
    #[default]
    Condensed,
    /// clarabel's sparse interior point (the reference backend).
    Clarabel,
}

impl QpBackendKind {
    /// The serde spelling (`"condensed"`, `"clarabel"`), for infos and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Condensed => "condensed",
            Self::Clarabel => "clarabel",
        }
    }
}

/// One MPC call's QP: the config's weights and bounds plus what changes from call to call.
#[derive(Clone, Copy)]
pub(crate) struct MpcProblem<'a> {
    pub config: &'a MpcConfig,
    /// The prediction model linearised at `xi0` (eq. 1).
    pub model: &'a DiscreteLinearModel,
    pub xi0: Vector4<f64>,
    /// Reference lateral position (m) and speed (m/s); the reference `x` advances at `v_ref` from `xi0`.
    pub y_ref: f64,
    pub v_ref: f64,
    /// Input `u_{-1}` applied during the previous control period (rate penalties).
    pub previous_input: [f64; 2],
    /// Steering bound of this call, rad (the config's, maybe tightened by the lateral-acceleration limit).
    pub steer_bound: f64,
    /// Safety half-planes for steps `k = 1..N` (`None` = no safety constraint).
    pub safety: Option<&'a [HalfPlane]>,
}

impl MpcProblem<'_> {
    pub fn horizon(&self) -> usize {
        self.config.horizon
    }

    /// `xi_ref` of step `k`: `(x_0 + k T v_ref, y_ref, 0, v_ref)`.
    pub fn reference(&self, k: usize) -> [f64; 4] {
        [self.xi0[0] + k as f64 * self.config.sampling_time_s() * self.v_ref, self.y_ref, 0.0, self.v_ref]
    }

    /// Diagonal state weights of step `k`: `Q` for `k < N`, the terminal `S` at `k = N`.
    pub fn state_weights(&self, k: usize) -> &[f64; 4] {
        if k == self.horizon() {
            &self.config.weights.terminal
        } else {
            &self.config.weights.state
        }
    }

    /// Hard input bounds `(lower, upper)` over `(a, delta)`.
    pub fn input_bounds(&self) -> ([f64; 2], [f64; 2]) {
        let b = &self.config.bounds;
        ([b.accel_min, -self.steer_bound], [b.accel_max, self.steer_bound])
    }

    /// Soft bounds `(lower, upper)` of the [`BOUNDED_STATES`] `y`, `psi`, `v`.
    pub fn state_limits(&self) -> [(f64, f64); 3] {
        let b = &self.config.bounds;
        [b.lateral(), (-b.psi_max, b.psi_max), (b.v_min, b.v_max)]
    }

    pub fn state_penalty(&self) -> &SlackPenalty {
        &self.config.state_slack_penalty
    }

    pub fn safety_penalty(&self) -> &SlackPenalty {
        &self.config.safety.slack_penalty
    }

    /// States `xi_0..xi_N` of the linearised model driven by `inputs` (what both backends' plans mean),
    /// into `states`' buffer.
    pub fn rollout_into(&self, inputs: &[[f64; 2]], states: &mut Vec<Vector4<f64>>) {
        states.clear();
        states.push(self.xi0);
        let mut xi = self.xi0;
        for u in inputs {
            xi = self.model.step(&xi, &Vector2::new(u[0], u[1]));
            states.push(xi);
        }
    }

    /// A plan's states, slacks and cost: what the inputs of any backend mean.
    #[cfg(test)]
    pub fn evaluate(&self, inputs: &[[f64; 2]]) -> PlanEvaluation {
        let mut plan = PlanEvaluation::default();
        self.evaluate_into(inputs, &mut plan);
        plan
    }

    /// A plan's states, slacks and cost (what the inputs of any backend mean), into `plan`'s buffers: an
    /// MPC call allocates nothing once they exist.
    pub fn evaluate_into(&self, inputs: &[[f64; 2]], plan: &mut PlanEvaluation) {
        self.rollout_into(inputs, &mut plan.states);
        self.slacks_into(plan);
        plan.objective = self.objective(inputs, &plan.states, &plan.bound_slacks, &plan.safety_slacks);
    }

    /// The soft-bound and safety violations of `plan.states` (a solved plan's, or a fallback's).
    pub fn slacks_into(&self, plan: &mut PlanEvaluation) {
        let limits = self.state_limits();
        let states = &plan.states;
        plan.bound_slacks.clear();
        plan.bound_slacks.extend(
            (1..=self.horizon()).map(|k| {
                std::array::from_fn(|q| soft_violation(states[k][BOUNDED_STATES[q]], limits[q].0, limits[q].1))
            }),
        );
        plan.safety_slacks.clear();
        if let Some(planes) = self.safety {
            plan.safety_slacks
                .extend((1..=self.horizon()).map(|k| (-planes[k - 1].margin([states[k][0], states[k][1]])).max(0.0)));
        }
    }

    /// The cost of eq. 2a (`k = 0` term included) plus the input-rate and slack penalties of a plan.
    fn objective(
        &self,
        inputs: &[[f64; 2]],
        states: &[Vector4<f64>],
        bound_slacks: &[[f64; 3]],
        safety_slacks: &[f64],
    ) -> f64 {
        let w = &self.config.weights;
        let horizon = self.horizon();
        let state = |k: usize| VehicleState::from_vector(&states[k]);
        let mut cost = w.terminal_cost(&state(horizon), self.reference(horizon));
        let mut previous = self.previous_input;
        for (k, u) in inputs.iter().enumerate() {
            cost += w.stage_cost(&state(k), self.reference(k), &ControlInput::from(*u));
            cost += (0..2).map(|i| w.input_rate[i] * (u[i] - previous[i]).powi(2)).sum::<f64>();
            previous = *u;
        }
        let penalty = |p: &SlackPenalty, s: f64| p.linear * s + p.quadratic * s * s;
        cost += bound_slacks.iter().flatten().map(|&s| penalty(self.state_penalty(), s)).sum::<f64>();
        cost += safety_slacks.iter().map(|&s| penalty(self.safety_penalty(), s)).sum::<f64>();
        cost
    }
}

/// What a plan (a backend's inputs) means, derived in one place for every backend.
#[derive(Debug, Clone, Default)]
pub(crate) struct PlanEvaluation {
    /// `xi_0..xi_N` of the linearised model.
    pub states: Vec<Vector4<f64>>,
    /// Soft-bound violations `(y, psi, v)` for `k = 1..N`; safety violations (empty without safety).
    pub bound_slacks: Vec<[f64; 3]>,
    pub safety_slacks: Vec<f64>,
    pub objective: f64,
}

/// How far `value` lies outside `[lower, upper]` (0 inside).
pub(crate) fn soft_violation(value: f64, lower: f64, upper: f64) -> f64 {
    (value - upper).max(lower - value).max(0.0)
}

/// How a backend's solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpConvergence {
    /// Converged to the requested tolerances (or verified optimal).
    Solved,
    /// Converged to reduced tolerances only; the plan is usable.
    AlmostSolved,
    /// Not converged: the inputs must not be used.
    Failed,
}

/// The outcome of one backend solve; the inputs are read with [`QpBackend::inputs`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct QpOutcome {
    pub convergence: QpConvergence,
    /// The backend's own status word, e.g. clarabel's `"Solved"` or `"MaxIterations"`.
    pub status: &'static str,
    /// Iterations of the backend (interior-point iterations; for the condensed backend also its dual
    /// active-set iterations).
    pub iterations: u32,
    /// The condensed backend's dual active-set method did not end in an accepted optimum within its limit
    /// and its interior point ran (always `false` for clarabel, which is an interior point throughout).
    pub interior_point: bool,
}

/// How the problem handed to [`QpBackend::solve`] relates to the one solved before by the same backend,
/// so a backend that warm-starts knows how to reuse what it found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum WarmStart {
    /// Nothing to reuse (first call, after a reset or a failed solve).
    Cold,
    /// The next control step: the previous solution's step `k + 1` is this problem's step `k`.
    ShiftedByOneStep,
    /// The same control step (an SQP pass with new safety half-planes).
    SameStep,
}

/// A QP solver for [`MpcProblem`]s of one fixed shape (horizon, safety on or off). Implementations keep
/// their workspace between calls and allocate nothing per call once built.
pub(crate) trait QpBackend: Send {
    fn solve(&mut self, problem: &MpcProblem<'_>, warm_start: WarmStart) -> Result<QpOutcome, ControllerError>;
    /// Inputs `u_0..u_{N-1}` of the last solve.
    fn inputs(&self) -> &[[f64; 2]];
    /// A copy that continues exactly like `self` (same warm-start information), if the backend allows it.
    fn try_clone(&self) -> Option<Box<dyn QpBackend>>;
    /// What the next solve reuses from the last one, for snapshots (`None`: nothing).
    fn warm_state(&self) -> Option<BackendWarmState> {
        None
    }
    /// Puts back what [`warm_state`](Self::warm_state) returned; an error for a state of another
    /// problem shape (a tampered snapshot).
    fn set_warm_state(&mut self, _state: Option<&BackendWarmState>) -> Result<(), ControllerError> {
        Ok(())
    }
}

/// A backend's warm start between calls: the condensed backend's last verified active set.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BackendWarmState(pub(crate) condensed::WarmActiveSet);
