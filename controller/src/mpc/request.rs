//! What an MPC call is asked (`MpcRequest`) and what it returns (`MpcSolution`, `MpcStatus`).

use serde::{Deserialize, Serialize};

use crate::model::{ControlInput, VehicleState};
use crate::qp::QpBackendKind;

/// Largest magnitude of a coordinate in the positions an MPC request carries (`tv_positions`,
/// `alternative_tv_positions`, `linearization_points`), metres: a million kilometres, beyond any road,
/// and far enough inside f64's range that the squares of the safety constraint and of a prediction's
/// error stay finite. A prediction beyond it is a predictor's fault, reported as such.
pub const MAX_POSITION_M: f64 = 1e9;

/// Largest speed a request's (or a simulation's) state may have, metres per second: above any speed a
/// vehicle can have within [`MAX_POSITION_M`] (from rest at the largest acceleration bound,
/// [`MAX_ACCEL_M_S2`](crate::MAX_ACCEL_M_S2), reaching it takes `v^2 / (2 a)` = 1e10 m), and low enough that
/// every cost of such a state is finite.
pub const MAX_STATE_SPEED_M_S: f64 = 1e6;

/// Whether a vehicle can be in `state`: finite, both coordinates within [`MAX_POSITION_M`], the heading
/// in `[-pi, pi]` (simulations wrap it) and `0 <= v <=` [`MAX_STATE_SPEED_M_S`]. What MPC requests,
/// scenario starts and restored snapshots are checked against ([`reachable_rule`] says it in errors).
pub fn is_reachable(state: &VehicleState) -> bool {
    state.is_finite()
        && state.x.abs() <= MAX_POSITION_M
        && state.y.abs() <= MAX_POSITION_M
        && state.psi.abs() <= std::f64::consts::PI
        && (0.0..=MAX_STATE_SPEED_M_S).contains(&state.v)
}

/// [`is_reachable`] in words, for the errors that refuse a state.
pub fn reachable_rule() -> String {
    format!(
        "finite values with |x|, |y| <= {MAX_POSITION_M:e} m, |psi| <= pi and 0 <= v <= {MAX_STATE_SPEED_M_S:e} m/s"
    )
}

/// What one MPC call is asked to do.
#[derive(Debug, Clone, Copy)]
pub struct MpcRequest<'a> {
    /// Current state `xi_0`; also the linearisation state of the prediction model.
    pub state: VehicleState,
    /// Reference lateral position, metres.
    pub y_ref: f64,
    /// Reference speed, metres per second.
    pub v_ref: f64,
    /// TV centre `[x, y]` (metres) for steps `k = 1..N`; `None` = no safety constraint.
    pub tv_positions: Option<&'a [[f64; 2]]>,
    /// A second prediction of the TV centre for steps `k = 1..N` (the hedge of
    /// [`OnsetHedge`](crate::OnsetHedge)): the safety constraint uses whichever of the two comes nearer
    /// to the EV's constant-speed positions (the smaller least ellipse value), i.e. the more binding one.
    pub alternative_tv_positions: Option<&'a [[f64; 2]]>,
    /// Explicit EV linearisation points for steps `k = 1..N`, overriding the config's mode.
    pub linearization_points: Option<&'a [[f64; 2]]>,
    /// Input applied during the previous control period (used by the rate penalties). Default zero.
    pub previous_input: Option<ControlInput>,
}

impl<'a> MpcRequest<'a> {
    /// A lane-keeping request without safety constraint.
    pub fn new(state: VehicleState, y_ref: f64, v_ref: f64) -> Self {
        Self {
            state,
            y_ref,
            v_ref,
            tv_positions: None,
            alternative_tv_positions: None,
            linearization_points: None,
            previous_input: None,
        }
    }

    pub fn with_tv_positions(mut self, tv_positions: &'a [[f64; 2]]) -> Self {
        self.tv_positions = Some(tv_positions);
        self
    }

    pub fn with_alternative_tv_positions(mut self, tv_positions: &'a [[f64; 2]]) -> Self {
        self.alternative_tv_positions = Some(tv_positions);
        self
    }

    pub fn with_linearization_points(mut self, points: &'a [[f64; 2]]) -> Self {
        self.linearization_points = Some(points);
        self
    }

    pub fn with_previous_input(mut self, input: ControlInput) -> Self {
        self.previous_input = Some(input);
        self
    }
}

/// How the returned plan was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MpcStatus {
    /// The QP was solved to the requested tolerances.
    Solved,
    /// clarabel converged to its reduced tolerances only; the plan is used as is.
    AlmostSolved,
    /// No QP pass was solved; the last solved plan, shifted by one more step per failed call, is returned.
    FallbackShiftedPlan,
    /// No QP pass was solved and no solved plan has steps left; full braking with zero steering.
    FallbackBraking,
}

impl MpcStatus {
    /// The serde spelling (`"solved"`, `"fallback_braking"`, ...), for infos and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Solved => "solved",
            Self::AlmostSolved => "almost_solved",
            Self::FallbackShiftedPlan => "fallback_shifted_plan",
            Self::FallbackBraking => "fallback_braking",
        }
    }

    pub fn is_fallback(&self) -> bool {
        matches!(self, Self::FallbackShiftedPlan | Self::FallbackBraking)
    }
}

/// The result of one MPC call.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcSolution {
    /// Planned inputs `u_0..u_{N-1}`; `inputs[0]` is the one to apply.
    pub inputs: Vec<ControlInput>,
    /// Predicted states `xi_0..xi_N` (start included) of the linearised model.
    pub states: Vec<VehicleState>,
    /// Safety slacks `s_1..s_N` in ellipse-value units (empty without safety constraint).
    pub safety_slacks: Vec<f64>,
    /// Soft-bound slacks `(y [m], psi [rad], v [m/s])` for `k = 1..N`.
    pub state_bound_slacks: Vec<[f64; 3]>,
    /// EV linearisation points `p_k` used for the safety constraint, metres (empty without safety).
    pub linearization_points: Vec<[f64; 2]>,
    pub status: MpcStatus,
    /// Status word of the backend whose plan is returned (or of the last failed solve), e.g. `"Solved"`.
    pub solver_status: String,
    /// The QP backend whose plan is returned (the configured one, or clarabel standing in for it).
    pub backend: QpBackendKind,
    /// QP passes of this call that the configured backend did not solve and clarabel was asked to.
    #[serde(alias = "clarabel_fallbacks")]
    pub clarabel_stand_ins: u32,
    /// QP passes of this call that went past the condensed backend's dual active-set method to its
    /// interior point (the slow path whose rate the benchmarks report).
    #[serde(default)]
    pub interior_point_passes: u32,
    /// Solver iterations summed over the SQP passes and backends.
    pub iterations: u32,
    /// Wall time of data update + solve, summed over the SQP passes, microseconds.
    pub solve_time_us: f64,
    /// Value of the cost eq. 2a (the constant `k = 0` term included) plus the input-rate and slack
    /// penalties of the returned plan (NaN for a fallback plan).
    pub objective: f64,
}

impl Default for MpcSolution {
    /// No plan yet: the buffers [`Mpc::solve_into`](crate::Mpc::solve_into) fills (empty, status
    /// `FallbackBraking`, objective NaN).
    fn default() -> Self {
        Self {
            inputs: Vec::new(),
            states: Vec::new(),
            safety_slacks: Vec::new(),
            state_bound_slacks: Vec::new(),
            linearization_points: Vec::new(),
            status: MpcStatus::FallbackBraking,
            solver_status: String::new(),
            backend: QpBackendKind::Condensed,
            clarabel_stand_ins: 0,
            interior_point_passes: 0,
            iterations: 0,
            solve_time_us: 0.0,
            objective: f64::NAN,
        }
    }
}

impl MpcSolution {
    /// The input to apply now.
    ///
    /// # Panics
    /// On a solution no solve has filled (the [`Default`] one): every solve returns `N >= 1` inputs.
    pub fn first_input(&self) -> ControlInput {
        self.inputs[0]
    }

    /// The largest safety slack of the plan, ellipse-value units (0 without a safety constraint): how far
    /// the plan gives up on the constraint, the one number a record keeps of it.
    pub fn max_safety_slack(&self) -> f64 {
        self.safety_slacks.iter().copied().fold(0.0, f64::max)
    }
}
