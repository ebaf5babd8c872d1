//! MPC settings. Defaults are the paper's numbers (Sec. II and IV-B); [`MpcConfig::comfort`] is an opt-in
//! preset for realistic drivers.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::model::{BicycleModel, ControlInput, VehicleState};
use crate::qp::{CondensedSettings, QpBackendKind};
use crate::safety::SafetyEllipse;
use crate::validation::{require_at_most, require_non_negative, require_ordered, require_positive};

/// Everything that defines one MPC (horizon, model, cost, bounds, safety treatment, solver settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcConfig {
    /// Prediction horizon `N`, steps. Paper: 10.
    pub horizon: usize,
    /// Sampling time `T`, seconds. `None` (default): the control period of the simulation the MPC runs in
    /// (the environment fills it in; one that is set must equal it); a standalone MPC uses the paper's
    /// [`PAPER_SAMPLING_TIME_S`]. Read it through [`sampling_time_s`](Self::sampling_time_s).
    pub dt: Option<f64>,
    pub vehicle: BicycleModel,
    pub weights: CostWeights,
    pub bounds: Bounds,
    pub safety: SafetyConfig,
    /// Penalty on the slacks of the soft `y`, `psi` and `v` bounds (per unit of the bounded quantity).
    pub state_slack_penalty: SlackPenalty,
    pub solver: SolverConfig,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            horizon: 10,
            dt: None,
            vehicle: BicycleModel::default(),
            weights: CostWeights::default(),
            bounds: Bounds::default(),
            safety: SafetyConfig::default(),
            state_slack_penalty: SlackPenalty::default(),
            solver: SolverConfig::default(),
        }
    }
}

/// Diagonal weights of the cost `sum ||xi_k - xi_ref||_Q^2 + ||u_k||_R^2 + ||xi_N - xi_ref||_S^2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CostWeights {
    /// `diag(Q)` over `(x, y, psi, v)`. Paper: `(0, 0.1, 0.001, 1)`.
    pub state: [f64; 4],
    /// `diag(S)`, the terminal weight, counted once. Paper: equal to `Q`.
    pub terminal: [f64; 4],
    /// `diag(R)` over `(a, delta)`. Paper: `(3, 0.5)`.
    pub input: [f64; 2],
    /// Weights on `(u_k - u_{k-1})^2` (jerk and steering rate per step; `u_{-1}` is the previous applied
    /// input). Paper: `(0, 0)`: the paper has no rate cost.
    pub input_rate: [f64; 2],
}

impl CostWeights {
    /// `||xi - xi_ref||_Q^2 + ||u||_R^2` with `Q = diag(state)`, `R = diag(input)`: one stage of eq. 2a,
    /// also the agents' reward.
    pub fn stage_cost(&self, state: &VehicleState, reference: [f64; 4], input: &ControlInput) -> f64 {
        tracking_cost(&self.state, state, reference)
            + self.input[0] * input.accel * input.accel
            + self.input[1] * input.steer * input.steer
    }

    /// The terminal term `||xi_N - xi_ref||_S^2`.
    pub fn terminal_cost(&self, state: &VehicleState, reference: [f64; 4]) -> f64 {
        tracking_cost(&self.terminal, state, reference)
    }
}

/// `sum_j weights[j] (xi[j] - reference[j])^2`.
fn tracking_cost(weights: &[f64; 4], state: &VehicleState, reference: [f64; 4]) -> f64 {
    let xi: [f64; 4] = (*state).into();
    (0..4).map(|j| weights[j] * (xi[j] - reference[j]).powi(2)).sum()
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            state: [0.0, 0.1, 0.001, 1.0],
            terminal: [0.0, 0.1, 0.001, 1.0],
            input: [3.0, 0.5],
            input_rate: [0.0, 0.0],
        }
    }
}

/// State bounds (soft) and input bounds (hard).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Bounds {
    /// Lowest lateral position, metres. `None` (default): derived from the road by the environment
    /// (half the vehicle width inside the right edge); a standalone MPC uses the paper's `l_veh = 1.0`.
    pub y_min: Option<f64>,
    /// Highest lateral position, metres. `None` (default): derived from the road by the environment
    /// (half the vehicle width inside the left edge); a standalone MPC uses the paper's
    /// `3 w_lane - l_veh = 14.75`.
    pub y_max: Option<f64>,
    /// `|psi| <= psi_max`, radians. Paper: 1.2.
    pub psi_max: f64,
    /// Lowest speed (a soft bound, at least 0), metres per second. Paper: 0.
    pub v_min: f64,
    /// Highest speed, metres per second. Paper: 70.
    pub v_max: f64,
    /// Lowest acceleration (strongest braking, below 0: the braking fallback applies it), metres per
    /// second squared. Paper: -9.
    pub accel_min: f64,
    /// Highest acceleration, metres per second squared. Paper: 6.
    pub accel_max: f64,
    /// `|delta| <= steer_max`, radians. Paper: 0.52.
    pub steer_max: f64,
    /// Optional bound on the lateral acceleration `v0^2 tan(delta) / L`, metres per second squared,
    /// imposed as a tighter steering bound at the current speed. Paper: none.
    pub max_lateral_accel: Option<f64>,
}

/// The paper's sampling time `T` (Sec. IV-B), seconds: the default of an MPC used without a simulation, and
/// the default control period of the environment's simulation.
pub const PAPER_SAMPLING_TIME_S: f64 = 0.2;

/// The paper's lateral bounds (Sec. IV-B road: three 5.25 m lanes, `l_veh = 1.0`), metres: the default of
/// an MPC used without a road. The env derives its MPCs' bounds from its road and vehicle footprint
/// instead (`SimConfig::mpc`); its tests hold the two equal on the paper's road.
pub const PAPER_LATERAL_BOUNDS_M: (f64, f64) = (1.0, 14.75);

impl Bounds {
    /// `(y_min, y_max)` in metres, the paper's where unset.
    pub fn lateral(&self) -> (f64, f64) {
        (self.y_min.unwrap_or(PAPER_LATERAL_BOUNDS_M.0), self.y_max.unwrap_or(PAPER_LATERAL_BOUNDS_M.1))
    }
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            y_min: None,
            y_max: None,
            psi_max: 1.2,
            v_min: 0.0,
            v_max: 70.0,
            accel_min: -9.0,
            accel_max: 6.0,
            steer_max: 0.52,
            max_lateral_accel: None,
        }
    }
}

/// Linear + quadratic penalty `linear * s + quadratic * s^2` on a non-negative slack `s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SlackPenalty {
    pub linear: f64,
    pub quadratic: f64,
}

impl Default for SlackPenalty {
    fn default() -> Self {
        Self { linear: 1e4, quadratic: 1e4 }
    }
}

/// Where the non-convex safety constraint is linearised for prediction step `k`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearizationMode {
    /// The current state propagated at constant speed and heading: robust, and it makes the EV brake as in
    /// the paper.
    #[default]
    ConstantSpeed,
    /// The previous call's planned position for step `k + 1` (time-aligned); constant speed on the first
    /// call or after a fallback.
    PreviousPlan,
    /// Constant speed, except at steps where the TV's predicted centre is laterally within the ellipse's
    /// semi-axis `b` of that point, i.e. in the EV's path: there the point directly behind the TV (ahead of
    /// it if the EV leads now), so the half-plane is a pure following distance. With the paper's radial
    /// projection a cut-in slightly off the EV's line tilts the half-plane, and with the paper's small
    /// lateral weight the EV then swerves past the TV (or, if faster, accelerates to overtake it);
    /// here it brakes. SQP refinements re-linearise at the new plan by the same rule. Used by
    /// [`MpcConfig::defensive`].
    CarFollowing,
}

/// Treatment of the TV safety constraint (eq. 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[derive(Default)]
pub struct SafetyConfig {
    pub ellipse: SafetyEllipse,
    /// Penalty on the safety slacks (ellipse-value units). Paper choice here: `1e4 s + 1e4 s^2`.
    pub slack_penalty: SlackPenalty,
    pub linearization: LinearizationMode,
    /// Extra sequential-QP passes: re-linearise at the new plan and solve again. Default 0.
    pub sqp_iterations: usize,
    /// A hedge against what no prediction can know yet (a manoeuvre that has not begun): the ellipse's
    /// semi-axes grow along the horizon. Default none (the paper's fixed ellipse).
    pub prediction_margin: PredictionMargin,
    /// A hedge for the first instants of a manoeuvre, read by the EV's predictive drivers. Default: the
    /// more binding of prediction and constant velocity for 1 s after an onset; `"none"` is the paper's.
    pub onset_hedge: OnsetHedge,
}

/// What the EV's predictive MPC drivers do in the first instants of the TV's manoeuvre, where a
/// prediction has seen only a few tenths of a second of it (and a wrong first guess of a learned model
/// would make the EV swerve). In JSON `"none"` or `{"constant_velocity_within": {"window_s": 1.0}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum OnsetHedge {
    /// The prediction alone (the paper's constraint).
    None,
    /// For `window_s` seconds after the TV's history first shows a lateral manoeuvre, the constraint uses
    /// whichever of the prediction and the constant-velocity one comes nearer to the EV, as a whole
    /// trajectory ([`crate::MpcRequest::alternative_tv_positions`]): the EV is at least as cautious as the
    /// conventional MPC while the manoeuvre begins. A predictor that sees the true future (the oracle)
    /// is not hedged.
    ConstantVelocityWithin { window_s: f64 },
}

impl Default for OnsetHedge {
    fn default() -> Self {
        Self::ConstantVelocityWithin { window_s: 1.0 }
    }
}

impl OnsetHedge {
    /// The hedge's window, seconds (0 = none).
    pub fn window_s(&self) -> f64 {
        match self {
            Self::None => 0.0,
            Self::ConstantVelocityWithin { window_s } => *window_s,
        }
    }
}

/// Growth of the safety ellipse's semi-axes with the prediction time `t_k = k T`: at step `k` the
/// constraint uses `a + longitudinal_m_per_s t_k` and `b + lateral_m_per_s t_k`, an uncertainty margin
/// for a TV that may start a manoeuvre within the horizon (a cut-in from the next lane shows only after
/// it begins, a control period or two too late for an EV close behind). Zero (the default) is the
/// paper's constraint.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionMargin {
    /// Metres per second of prediction time, added to `a`.
    pub longitudinal_m_per_s: f64,
    /// Metres per second of prediction time, added to `b`.
    pub lateral_m_per_s: f64,
}

/// Longest accepted onset hedge window, seconds (a lane change takes a few seconds).
pub const MAX_HEDGE_WINDOW_S: f64 = 10.0;

/// Largest accepted margin growth, metres per second (a TV moves laterally at a few m/s at most).
pub const MAX_PREDICTION_MARGIN_M_PER_S: f64 = 50.0;

impl SafetyConfig {
    /// The ellipse of prediction step `k` (1-based; `dt` seconds apart), margin included.
    pub fn ellipse_at_step(&self, k: usize, dt: f64) -> SafetyEllipse {
        let t = k as f64 * dt;
        SafetyEllipse {
            semi_axis_x: self.ellipse.semi_axis_x + self.prediction_margin.longitudinal_m_per_s * t,
            semi_axis_y: self.ellipse.semi_axis_y + self.prediction_margin.lateral_m_per_s * t,
        }
    }
}

/// QP solver settings: which backend solves the MPC's QP, the condensed backend's settings, and
/// clarabel's (used when `backend = "clarabel"` and whenever clarabel stands in for the condensed backend).
/// clarabel's defaults are its own, except iterative refinement, which is off: on this QP it changes `u` by
/// less than clarabel's own tolerance, so it would cost time for nothing (docs/architecture.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverConfig {
    /// `"condensed"` (default: states eliminated, warm-started active set, dense interior point) or
    /// `"clarabel"` (the sparse reference solver).
    pub backend: QpBackendKind,
    pub condensed: CondensedSettings,
    /// clarabel's gap and feasibility tolerances.
    pub tol_gap_abs: f64,
    pub tol_gap_rel: f64,
    pub tol_feas: f64,
    /// Interior-point iteration limit of either backend.
    pub max_iter: u32,
    pub iterative_refinement: bool,
    pub equilibrate: bool,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            backend: QpBackendKind::default(),
            condensed: CondensedSettings::default(),
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-8,
            max_iter: 200,
            iterative_refinement: false,
            equilibrate: true,
        }
    }
}

impl SolverConfig {
    /// clarabel with tight tolerances, for comparing optima in tests (`tol_gap_rel = 1e-12`).
    pub fn tight() -> Self {
        Self {
            backend: QpBackendKind::Clarabel,
            tol_gap_abs: 1e-12,
            tol_gap_rel: 1e-12,
            tol_feas: 1e-12,
            iterative_refinement: true,
            ..Self::default()
        }
    }
}

/// Builds one preset's config.
type PresetConstructor = fn() -> MpcConfig;

/// The named presets, in the order they are listed to users.
const PRESET_TABLE: [(&str, PresetConstructor); 4] = [
    ("paper", MpcConfig::paper),
    ("comfort", MpcConfig::comfort),
    ("defensive", MpcConfig::defensive),
    ("hedged", MpcConfig::hedged),
];

impl MpcConfig {
    /// The sampling time `T` in seconds: `dt`, or the paper's where unset.
    pub fn sampling_time_s(&self) -> f64 {
        self.dt.unwrap_or(PAPER_SAMPLING_TIME_S)
    }

    /// The paper's MPC (same as `Default`).
    pub fn paper() -> Self {
        Self::default()
    }

    /// Opt-in realistic driver: jerk and steering-rate penalties and a 4 m/s^2 lateral-acceleration bound.
    /// The paper's weights make the MPC steer at the 0.52 rad limit on its first step.
    pub fn comfort() -> Self {
        let mut c = Self::default();
        c.weights.input_rate = [1.0, 200.0];
        c.weights.input = [3.0, 20.0];
        c.bounds.max_lateral_accel = Some(4.0);
        c
    }

    /// [`comfort`](Self::comfort) with the [`CarFollowing`](LinearizationMode::CarFollowing) safety
    /// linearisation: an EV that brakes for a cut-in instead of swerving (the README's evaluation shows
    /// the difference to the paper's preset).
    pub fn defensive() -> Self {
        let mut c = Self::comfort();
        c.safety.linearization = LinearizationMode::CarFollowing;
        c
    }

    /// [`defensive`](Self::defensive) with both hedges of the safety constraint: the onset hedge (the
    /// default) and a prediction margin whose lateral semi-axis grows 2 m per second of prediction time,
    /// for a cut-in that no prediction can see before it begins (docs/interaction.md compares the hedges).
    pub fn hedged() -> Self {
        let mut c = Self::defensive();
        c.safety.prediction_margin.lateral_m_per_s = 2.0;
        c
    }

    /// The preset called `name`, one of [`preset_names`](Self::preset_names).
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        PRESET_TABLE.iter().find(|(n, _)| *n == name).map(|(_, make)| make()).ok_or_else(|| {
            let names: Vec<&str> = Self::preset_names().collect();
            ConfigError::new("preset", format!("unknown MPC preset {name:?}; expected one of {names:?}"))
        })
    }

    /// Names accepted by [`preset`](Self::preset).
    pub fn preset_names() -> impl Iterator<Item = &'static str> {
        PRESET_TABLE.iter().map(|(name, _)| *name)
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.horizon == 0 || self.horizon > 200 {
            return Err(ConfigError::new("horizon", format!("must be in 1..=200, got {}", self.horizon)));
        }
        if let Some(dt) = self.dt {
            require_positive("dt", dt)?;
            require_at_most("dt", dt, MAX_DT_S)?;
        }
        self.vehicle.validate()?;
        let w = &self.weights;
        for (i, &q) in w.state.iter().enumerate() {
            require_non_negative(format_args!("weights.state[{i}]"), q)?;
            require_at_most(format_args!("weights.state[{i}]"), q, MAX_WEIGHT)?;
        }
        for (i, &q) in w.terminal.iter().enumerate() {
            require_non_negative(format_args!("weights.terminal[{i}]"), q)?;
            require_at_most(format_args!("weights.terminal[{i}]"), q, MAX_WEIGHT)?;
        }
        for (i, &r) in w.input.iter().enumerate() {
            require_positive(format_args!("weights.input[{i}]"), r)?;
            require_at_most(format_args!("weights.input[{i}]"), r, MAX_WEIGHT)?;
        }
        for (i, &r) in w.input_rate.iter().enumerate() {
            require_non_negative(format_args!("weights.input_rate[{i}]"), r)?;
            require_at_most(format_args!("weights.input_rate[{i}]"), r, MAX_WEIGHT)?;
        }
        let b = &self.bounds;
        let (y_min, y_max) = b.lateral();
        require_ordered("bounds.y_min", y_min, "bounds.y_max", y_max)?;
        require_positive("bounds.psi_max", b.psi_max)?;
        require_ordered("bounds.v_min", b.v_min, "bounds.v_max", b.v_max)?;
        // A vehicle never reverses, so a speed bound below 0 would never bind.
        require_non_negative("bounds.v_min", b.v_min)?;
        require_at_most("bounds.v_min", b.v_min, MAX_SPEED_M_S)?;
        require_at_most("bounds.v_max", b.v_max, MAX_SPEED_M_S)?;
        require_ordered("bounds.accel_min", b.accel_min, "bounds.accel_max", b.accel_max)?;
        require_at_most("bounds.accel_min", b.accel_min, MAX_ACCEL_M_S2)?;
        require_at_most("bounds.accel_max", b.accel_max, MAX_ACCEL_M_S2)?;
        // The braking fallback applies `accel_min`: it must brake.
        if b.accel_min >= 0.0 {
            return Err(ConfigError::new(
                "bounds.accel_min",
                format!("must be below 0 (braking), got {}", b.accel_min),
            ));
        }
        require_positive("bounds.steer_max", b.steer_max)?;
        if b.steer_max >= std::f64::consts::FRAC_PI_2 {
            return Err(ConfigError::new("bounds.steer_max", format!("must be below pi/2 rad, got {}", b.steer_max)));
        }
        if let Some(a_lat) = b.max_lateral_accel {
            require_positive("bounds.max_lateral_accel", a_lat)?;
        }
        self.safety.ellipse.validate()?;
        require_slack_penalty("safety.slack_penalty", &self.safety.slack_penalty)?;
        require_slack_penalty("state_slack_penalty", &self.state_slack_penalty)?;
        for (field, v) in [
            ("safety.prediction_margin.longitudinal_m_per_s", self.safety.prediction_margin.longitudinal_m_per_s),
            ("safety.prediction_margin.lateral_m_per_s", self.safety.prediction_margin.lateral_m_per_s),
        ] {
            if !(v.is_finite() && (0.0..=MAX_PREDICTION_MARGIN_M_PER_S).contains(&v)) {
                return Err(ConfigError::new(
                    field,
                    format!("must be in [0, {MAX_PREDICTION_MARGIN_M_PER_S}] m/s, got {v}"),
                ));
            }
        }
        let hedge = self.safety.onset_hedge.window_s();
        if !(hedge.is_finite() && hedge > 0.0 || self.safety.onset_hedge == OnsetHedge::None)
            || hedge > MAX_HEDGE_WINDOW_S
        {
            return Err(ConfigError::new(
                "safety.onset_hedge.window_s",
                format!("must be in (0, {MAX_HEDGE_WINDOW_S}] s (or the hedge \"none\"), got {hedge}"),
            ));
        }
        if self.safety.sqp_iterations > 20 {
            return Err(ConfigError::new(
                "safety.sqp_iterations",
                format!("must be at most 20, got {}", self.safety.sqp_iterations),
            ));
        }
        let s = &self.solver;
        require_positive("solver.tol_gap_abs", s.tol_gap_abs)?;
        require_positive("solver.tol_gap_rel", s.tol_gap_rel)?;
        require_positive("solver.tol_feas", s.tol_feas)?;
        if s.max_iter == 0 || s.max_iter > 10_000 {
            return Err(ConfigError::new("solver.max_iter", format!("must be in 1..=10000, got {}", s.max_iter)));
        }
        let c = &s.condensed;
        if !(c.tolerance.is_finite() && c.tolerance > 0.0 && c.tolerance < 1e-3) {
            return Err(ConfigError::new(
                "solver.condensed.tolerance",
                format!("must be in (0, 1e-3), got {}", c.tolerance),
            ));
        }
        if c.max_dual_iterations > 1000 {
            return Err(ConfigError::new(
                "solver.condensed.max_dual_iterations",
                format!("must be at most 1000, got {}", c.max_dual_iterations),
            ));
        }
        Ok(())
    }
}

/// Largest accepted cost weight: larger ones only make the QP ill-conditioned (the paper's are <= 3).
pub const MAX_WEIGHT: f64 = 1e6;
/// Largest accepted slack penalty coefficient (the default is 1e4).
pub const MAX_SLACK_PENALTY: f64 = 1e8;
/// Largest accepted speed bound, metres per second (the paper's is 70).
pub const MAX_SPEED_M_S: f64 = 150.0;
/// Largest accepted acceleration bound magnitude, metres per second squared (the paper's are -9 / 6).
pub const MAX_ACCEL_M_S2: f64 = 50.0;
/// Largest accepted sampling time, seconds (the paper's is 0.2).
pub const MAX_DT_S: f64 = 5.0;

fn require_slack_penalty(field: &str, p: &SlackPenalty) -> Result<(), ConfigError> {
    require_non_negative(format_args!("{field}.linear"), p.linear)?;
    require_positive(format_args!("{field}.quadratic"), p.quadratic)?;
    require_at_most(format_args!("{field}.linear"), p.linear, MAX_SLACK_PENALTY)?;
    require_at_most(format_args!("{field}.quadratic"), p.quadratic, MAX_SLACK_PENALTY)
}
