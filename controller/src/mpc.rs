//! The MPC of the paper (eq. 2): one call linearises the model at the current state, convexifies the
//! safety set around the TV's predicted positions, solves the QP and, if the solve fails, falls back to a
//! safe plan instead of failing.

use std::time::Instant;

use clarabel::solver::SolverStatus;
use serde::{Deserialize, Serialize};

use crate::config::{LinearizationMode, MpcConfig};
use crate::error::ControllerError;
use crate::linear_model::DiscreteLinearModel;
use crate::model::{ControlInput, VehicleState};
use crate::qp::MpcQp;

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
    /// Explicit EV linearisation points for steps `k = 1..N`, overriding the config's mode.
    pub linearization_points: Option<&'a [[f64; 2]]>,
    /// Input applied during the previous control period (used by the rate penalties). Default zero.
    pub previous_input: Option<ControlInput>,
}

impl<'a> MpcRequest<'a> {
    /// A lane-keeping request without safety constraint.
    pub fn new(state: VehicleState, y_ref: f64, v_ref: f64) -> Self {
        Self { state, y_ref, v_ref, tv_positions: None, linearization_points: None, previous_input: None }
    }

    pub fn with_tv_positions(mut self, tv_positions: &'a [[f64; 2]]) -> Self {
        self.tv_positions = Some(tv_positions);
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
    /// clarabel converged to the requested tolerances.
    Solved,
    /// clarabel converged to its reduced tolerances only; the plan is used as is.
    AlmostSolved,
    /// The solve failed; the previous plan shifted by one step is returned.
    FallbackShiftedPlan,
    /// The solve failed and no previous plan was left; full braking with zero steering is returned.
    FallbackBraking,
}

impl MpcStatus {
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
    /// clarabel's status of the last QP solved in this call, e.g. `"Solved"`.
    pub solver_status: String,
    /// Interior-point iterations summed over the SQP passes.
    pub iterations: u32,
    /// Wall time of data update + solve, summed over the SQP passes, microseconds.
    pub solve_time_us: f64,
    /// Value of the cost eq. 2a plus slack penalties (NaN for a fallback plan).
    pub objective: f64,
}

impl MpcSolution {
    /// The input to apply now.
    pub fn first_input(&self) -> ControlInput {
        self.inputs[0]
    }
}

/// A persistent MPC: keeps one clarabel solver per QP shape and the previous plan.
pub struct Mpc {
    config: MpcConfig,
    qp_with_safety: Option<MpcQp>,
    qp_without_safety: Option<MpcQp>,
    previous_plan: Option<PreviousPlan>,
}

#[derive(Debug, Clone)]
struct PreviousPlan {
    inputs: Vec<ControlInput>,
    states: Vec<VehicleState>,
    /// Whether `states` came from a solved QP (only then is it a valid linearisation source).
    solved: bool,
}

impl Clone for Mpc {
    /// Same config and previous plan; the clarabel solvers are rebuilt on the next call (results agree
    /// to solver tolerance, not bit for bit, because equilibration is recomputed).
    fn clone(&self) -> Self {
        Self { config: self.config.clone(), qp_with_safety: None, qp_without_safety: None, previous_plan: self.previous_plan.clone() }
    }
}

impl Mpc {
    /// Validates `config` and prepares the controller. The QP is built on the first call.
    pub fn new(config: MpcConfig) -> Result<Self, ControllerError> {
        config.validate()?;
        Ok(Self { config, qp_with_safety: None, qp_without_safety: None, previous_plan: None })
    }

    pub fn config(&self) -> &MpcConfig {
        &self.config
    }

    /// Replaces the config (validated first), keeping the previous plan; the QPs are rebuilt lazily.
    pub fn set_config(&mut self, config: MpcConfig) -> Result<(), ControllerError> {
        config.validate()?;
        if config.horizon != self.config.horizon {
            self.previous_plan = None;
        }
        self.config = config;
        self.qp_with_safety = None;
        self.qp_without_safety = None;
        Ok(())
    }

    /// Starts afresh (new episode): forgets the previous plan and the solvers, whose equilibration is
    /// computed from the first problem they see - so an episode's results never depend on the episodes
    /// that ran before it.
    pub fn reset(&mut self) {
        self.previous_plan = None;
        self.qp_with_safety = None;
        self.qp_without_safety = None;
    }

    /// Solves one MPC problem. Errors only on unusable requests; solver failures produce a fallback plan.
    pub fn solve(&mut self, request: &MpcRequest<'_>) -> Result<MpcSolution, ControllerError> {
        self.validate_request(request)?;
        let n = self.config.horizon;
        let dt = self.config.dt;
        let xi0 = request.state.to_vector();
        let linear = DiscreteLinearModel::around(&self.config.vehicle, &xi0, dt);
        let previous_input = request.previous_input.unwrap_or(ControlInput::ZERO);
        let steer_bound = self.steer_bound(request.state.v);
        let with_safety = request.tv_positions.is_some();

        let mut points: Vec<[f64; 2]> = match (request.tv_positions, request.linearization_points) {
            (None, _) => Vec::new(),
            (Some(_), Some(p)) => p.to_vec(),
            (Some(tv), None) => self.default_linearization_points(&request.state, tv),
        };

        let config = &self.config;
        let slot = if with_safety { &mut self.qp_with_safety } else { &mut self.qp_without_safety };
        let qp = slot.get_or_insert_with(|| MpcQp::new(config, with_safety));
        let started = Instant::now();
        qp.set_dynamics(&linear, &xi0);
        qp.set_input_bounds(config, steer_bound);
        let x_ref = |k: usize| request.state.x + k as f64 * dt * request.v_ref;
        qp.set_reference(config, x_ref, request.y_ref, request.v_ref, [previous_input.accel, previous_input.steer]);

        let passes = if with_safety { 1 + config.safety.sqp_iterations } else { 1 };
        let mut iterations = 0;
        let mut outcome = None;
        for pass in 0..passes {
            if let Some(tv) = request.tv_positions {
                for k in 1..=n {
                    let plane = config.safety.ellipse.tangent_half_plane(points[k - 1], tv[k - 1]);
                    qp.set_safety(k, &plane);
                }
            }
            let result = qp.solve()?;
            iterations += result.iterations;
            let converged = matches!(result.status, SolverStatus::Solved | SolverStatus::AlmostSolved);
            outcome = Some(result);
            if !converged {
                break;
            }
            if let (true, Some(tv)) = (pass + 1 < passes, request.tv_positions) {
                let z = qp.primal();
                let plan = (1..=n).map(|k| [z[qp.layout.xi(k, 0)], z[qp.layout.xi(k, 1)]]).collect();
                points = car_following_points(config, &request.state, tv, plan);
            }
        }
        let solve_time_us = started.elapsed().as_secs_f64() * 1e6;
        let outcome = outcome.expect("at least one QP pass runs");
        let solver_status = format!("{:?}", outcome.status);

        let solution = match outcome.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let (inputs, states) = qp.plan(&linear, &xi0);
                let inputs = inputs.into_iter().map(ControlInput::from).collect();
                let states = states.iter().map(VehicleState::from_vector).collect();
                let z = qp.primal();
                let layout = qp.layout;
                let safety_slacks =
                    if with_safety { (1..=n).map(|k| z[layout.safety_slack(k)].max(0.0)).collect() } else { Vec::new() };
                let state_bound_slacks = (1..=n)
                    .map(|k| std::array::from_fn(|q| z[layout.bound_slack(k, q)].max(0.0)))
                    .collect();
                MpcSolution {
                    inputs,
                    states,
                    safety_slacks,
                    state_bound_slacks,
                    linearization_points: points,
                    status: if outcome.status == SolverStatus::Solved { MpcStatus::Solved } else { MpcStatus::AlmostSolved },
                    solver_status,
                    iterations,
                    solve_time_us,
                    objective: outcome.objective,
                }
            }
            _ => self.fallback(&linear, request.state, points, solver_status, iterations, solve_time_us),
        };
        self.previous_plan = Some(PreviousPlan {
            inputs: solution.inputs.clone(),
            states: solution.states.clone(),
            solved: !solution.status.is_fallback(),
        });
        Ok(solution)
    }

    /// Steering bound at speed `v`: the config's, tightened by the optional lateral-acceleration limit
    /// `v^2 tan(delta) / L <= a_lat`.
    fn steer_bound(&self, v: f64) -> f64 {
        let b = &self.config.bounds;
        match b.max_lateral_accel {
            Some(a_lat) if v.abs() > 1e-3 => b.steer_max.min((a_lat * self.config.vehicle.wheelbase() / (v * v)).atan()),
            _ => b.steer_max,
        }
    }

    fn default_linearization_points(&self, state: &VehicleState, tv: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let n = self.config.horizon;
        let constant_speed = || {
            let (sin, cos) = state.psi.sin_cos();
            (1..=n)
                .map(|k| {
                    let d = k as f64 * self.config.dt * state.v;
                    [state.x + d * cos, state.y + d * sin]
                })
                .collect()
        };
        match (&self.config.safety.linearization, &self.previous_plan) {
            (LinearizationMode::PreviousPlan, Some(plan)) if plan.solved => {
                // Previous step k + 1 is this call's step k; extrapolate the last one linearly.
                let s = &plan.states;
                (1..=n)
                    .map(|k| {
                        if k + 1 <= n {
                            s[k + 1].position()
                        } else {
                            [2.0 * s[n].x - s[n - 1].x, 2.0 * s[n].y - s[n - 1].y]
                        }
                    })
                    .collect()
            }
            (LinearizationMode::CarFollowing, _) => car_following_points(&self.config, state, tv, constant_speed()),
            _ => constant_speed(),
        }
    }

    /// Shifted previous plan if one is left, else full braking with zero steering; states are the
    /// linearised model's rollout of those inputs.
    fn fallback(
        &self,
        linear: &DiscreteLinearModel,
        state: VehicleState,
        linearization_points: Vec<[f64; 2]>,
        solver_status: String,
        iterations: u32,
        solve_time_us: f64,
    ) -> MpcSolution {
        let n = self.config.horizon;
        let (inputs, status): (Vec<ControlInput>, MpcStatus) = match &self.previous_plan {
            Some(plan) if plan.inputs.len() == n && n > 1 && plan.solved => {
                let mut shifted = plan.inputs[1..].to_vec();
                shifted.push(plan.inputs[n - 1]);
                (shifted, MpcStatus::FallbackShiftedPlan)
            }
            _ => (vec![ControlInput::new(self.config.bounds.accel_min, 0.0); n], MpcStatus::FallbackBraking),
        };
        let mut states = vec![state];
        let mut xi = state.to_vector();
        for u in &inputs {
            xi = linear.step(&xi, &u.to_vector());
            states.push(VehicleState::from_vector(&xi));
        }
        MpcSolution {
            inputs,
            states,
            safety_slacks: Vec::new(),
            state_bound_slacks: Vec::new(),
            linearization_points,
            status,
            solver_status,
            iterations,
            solve_time_us,
            objective: f64::NAN,
        }
    }

    fn validate_request(&self, r: &MpcRequest<'_>) -> Result<(), ControllerError> {
        let n = self.config.horizon;
        if !r.state.is_finite() {
            return Err(ControllerError::invalid_request("state", format!("must be finite, got {:?}", <[f64; 4]>::from(r.state))));
        }
        if !r.y_ref.is_finite() {
            return Err(ControllerError::invalid_request("y_ref", "must be finite"));
        }
        if !r.v_ref.is_finite() {
            return Err(ControllerError::invalid_request("v_ref", "must be finite"));
        }
        for (name, points) in [("tv_positions", r.tv_positions), ("linearization_points", r.linearization_points)] {
            if let Some(p) = points {
                if p.len() != n {
                    return Err(ControllerError::invalid_request(name, format!("needs {n} points (k = 1..N), got {}", p.len())));
                }
                if p.iter().flatten().any(|c| !c.is_finite()) {
                    return Err(ControllerError::invalid_request(name, "must be finite"));
                }
            }
        }
        if r.linearization_points.is_some() && r.tv_positions.is_none() {
            return Err(ControllerError::invalid_request("linearization_points", "only used with tv_positions"));
        }
        if let Some(u) = r.previous_input {
            if !u.is_finite() {
                return Err(ControllerError::invalid_request("previous_input", "must be finite"));
            }
        }
        Ok(())
    }
}

/// With [`LinearizationMode::CarFollowing`], `points` (EV positions for steps 1..N) with each in-path one
/// replaced by [`SafetyEllipse::car_following_point`](crate::SafetyEllipse::car_following_point); other
/// modes keep `points`. The side (behind or ahead) is the one at the first prediction step for the
/// whole horizon: a faster EV's constant-speed points pass the TV, and projecting those would ask it to
/// overtake.
fn car_following_points(config: &MpcConfig, state: &VehicleState, tv: &[[f64; 2]], points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    if config.safety.linearization != LinearizationMode::CarFollowing {
        return points;
    }
    let ellipse = &config.safety.ellipse;
    let behind = tv.first().map_or(true, |c| state.x <= c[0]);
    points.into_iter().zip(tv).map(|(p, &c)| ellipse.car_following_point(p, c, behind)).collect()
}

#[cfg(test)]
impl Mpc {
    /// The QP solved by the last call with (or without) safety, for KKT checks.
    pub(crate) fn last_qp(&self, with_safety: bool) -> Option<&MpcQp> {
        if with_safety { self.qp_with_safety.as_ref() } else { self.qp_without_safety.as_ref() }
    }
}
