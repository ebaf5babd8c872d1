//! The MPC of the paper (eq. 2): one call linearises the model at the current state, convexifies the
//! safety set around the TV's predicted positions, solves the QP with the configured backend (clarabel
//! standing in when the condensed backend does not converge) and, if no solve succeeds, falls back to a
//! safe plan instead of failing.

mod request;
mod solvers;

pub use request::{
    is_reachable, reachable_rule, MpcRequest, MpcSolution, MpcStatus, MAX_POSITION_M, MAX_STATE_SPEED_M_S,
};
use solvers::QpSolvers;
pub use solvers::SolverState;

use std::time::Instant;

use crate::config::{LinearizationMode, MpcConfig};
use crate::error::ControllerError;
use crate::linear_model::DiscreteLinearModel;
use crate::model::{ControlInput, VehicleState};
use crate::qp::{MpcProblem, PlanEvaluation, QpBackendKind, QpConvergence, QpOutcome};
use crate::safety::HalfPlane;

/// How far, as a share of the bounded range, a restored plan's inputs may lie beyond the input bounds:
/// every solver keeps them to its tolerance (relative, bounded by the config's validation; clarabel's
/// almost-solved results to its reduced one), far inside this, while a tampered plan lies far outside.
const PLAN_BOUND_SLACK: f64 = 0.01;

/// A persistent MPC: keeps one QP backend per problem shape (with and without safety constraint), its
/// warm-start information and the previous plan.
pub struct Mpc {
    config: MpcConfig,
    /// Indexed by `with_safety as usize`.
    solvers: [Option<QpSolvers>; 2],
    previous_plan: Option<PreviousPlan>,
    buffers: CallBuffers,
}

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct PreviousPlan {
    inputs: Vec<ControlInput>,
    states: Vec<VehicleState>,
    /// Control steps since the plan was solved (0: this call's own solved plan; the fallback shifts it).
    shifts: usize,
    braking: bool,
}

/// What an [`Mpc`] carries from one call to the next (its previous plan and each problem shape's warm
/// start), serialisable: [`Mpc::set_state`] on an MPC of the same config continues like the one that
/// [`Mpc::state`] was read from - bit for bit with the condensed backend (clarabel, which keeps nothing
/// but its equilibration, is built afresh).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MpcState {
    previous_plan: Option<PreviousPlan>,
    /// Indexed like [`Mpc::solvers`]; `None` for a shape not solved yet.
    solvers: [Option<SolverState>; 2],
}

/// Scratch of one call's SQP passes, sized by the first call and reused by every later one, so that a call
/// on the condensed backend allocates nothing (clarabel, standing in, allocates its own).
#[derive(Default)]
struct CallBuffers {
    /// Linearisation points of the pass being solved, and of the pass after it.
    points: Vec<[f64; 2]>,
    next_points: Vec<[f64; 2]>,
    planes: Vec<HalfPlane>,
    /// The last converged pass: its inputs, linearisation points and half-planes.
    best_inputs: Vec<[f64; 2]>,
    best_points: Vec<[f64; 2]>,
    best_planes: Vec<HalfPlane>,
    plan: PlanEvaluation,
}

impl Clone for Mpc {
    /// Same config, previous plan and (for the condensed backend) solver state, so the copy continues
    /// bit for bit like the original; clarabel solvers are rebuilt on the next call (results agree to
    /// solver tolerance, not bit for bit, because equilibration is recomputed).
    fn clone(&self) -> Self {
        let solvers = std::array::from_fn(|i| self.solvers[i].as_ref().map(|s| s.clone_for(&self.config, i == 1)));
        Self {
            config: self.config.clone(),
            solvers,
            previous_plan: self.previous_plan.clone(),
            buffers: CallBuffers::default(),
        }
    }
}

impl Mpc {
    /// Validates `config` and prepares the controller. The QP is built on the first call.
    pub fn new(config: MpcConfig) -> Result<Self, ControllerError> {
        config.validate()?;
        Ok(Self { config, solvers: [None, None], previous_plan: None, buffers: CallBuffers::default() })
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
        self.solvers = [None, None];
        Ok(())
    }

    /// Whether a restored plan is one this MPC could have made: its horizon, inputs within the bounds
    /// (which a solved plan, a shifted one and the braking fallback all keep, to the solvers' tolerance)
    /// and finite states. Its inputs are applied when a later call fails (the fallback), so a readable
    /// snapshot's are checked like its vehicles; its states only linearise the next call (a fallback
    /// rolls the inputs out afresh), and the linearised model's rollout has no bound of its own to hold
    /// them to (it starts from any reachable state, out to `MAX_POSITION_M`).
    fn check_plan(&self, plan: &PreviousPlan) -> Result<(), ControllerError> {
        let n = self.config.horizon;
        let invalid =
            |field: &str, reason: String| Err(ControllerError::invalid_state(format!("previous_plan.{field}"), reason));
        if plan.inputs.len() != n || plan.states.len() != n + 1 {
            return Err(ControllerError::invalid_state(
                "previous_plan",
                format!("{} inputs and {} states for a horizon of {n}", plan.inputs.len(), plan.states.len()),
            ));
        }
        let b = &self.config.bounds;
        let within = |value: f64, low: f64, high: f64| {
            let slack = PLAN_BOUND_SLACK * (high - low);
            value >= low - slack && value <= high + slack
        };
        if let Some(k) = plan
            .inputs
            .iter()
            .position(|u| !(within(u.accel, b.accel_min, b.accel_max) && within(u.steer, -b.steer_max, b.steer_max)))
        {
            return invalid(
                "inputs",
                format!(
                    "input {k} is ({}, {}); inputs must keep accel_min..=accel_max ({}..={}) and |steer| <= steer_max ({})",
                    plan.inputs[k].accel, plan.inputs[k].steer, b.accel_min, b.accel_max, b.steer_max
                ),
            );
        }
        if let Some(k) = plan.states.iter().position(|s| !s.is_finite()) {
            let s = plan.states[k];
            return invalid("states", format!("state {k} is [{}, {}, {}, {}]; must be finite", s.x, s.y, s.psi, s.v));
        }
        Ok(())
    }

    /// See [`MpcState`].
    pub fn state(&self) -> MpcState {
        MpcState {
            previous_plan: self.previous_plan.clone(),
            solvers: std::array::from_fn(|i| self.solvers[i].as_ref().map(QpSolvers::state)),
        }
    }

    /// Puts this MPC in `state` (see [`MpcState`]); an error, leaving the MPC as it was, for a state that
    /// does not fit its config (a plan of another horizon or outside the input bounds, an active set of
    /// another problem shape).
    pub fn set_state(&mut self, state: &MpcState) -> Result<(), ControllerError> {
        if let Some(plan) = &state.previous_plan {
            self.check_plan(plan)?;
        }
        let mut solvers = [None, None];
        for (i, slot) in state.solvers.iter().enumerate() {
            if let Some(s) = slot {
                solvers[i] = Some(QpSolvers::from_state(&self.config, i == 1, s)?);
            }
        }
        self.solvers = solvers;
        self.previous_plan = state.previous_plan.clone();
        Ok(())
    }

    /// Starts afresh (new episode): forgets the previous plan and the warm starts, and drops clarabel
    /// solvers (their equilibration is computed from the first problem they see) - so an episode's results
    /// never depend on the episodes that ran before it. The condensed backend's buffers are kept: a cold
    /// solve overwrites all of them.
    pub fn reset(&mut self) {
        self.previous_plan = None;
        for slot in &mut self.solvers {
            if !slot.as_mut().is_some_and(QpSolvers::restart) {
                *slot = None;
            }
        }
    }

    /// Solves one MPC problem. Errors only on unusable requests; solver failures produce a fallback plan.
    pub fn solve(&mut self, request: &MpcRequest<'_>) -> Result<MpcSolution, ControllerError> {
        let mut solution = MpcSolution::default();
        self.solve_into(request, &mut solution)?;
        Ok(solution)
    }

    /// [`solve`](Self::solve) into `solution`'s buffers: with the condensed backend a call then allocates
    /// nothing (a closed loop reuses one solution). On an error `solution` is left unspecified.
    pub fn solve_into(&mut self, request: &MpcRequest<'_>, solution: &mut MpcSolution) -> Result<(), ControllerError> {
        request.validate(&self.config)?;
        // With two predictions, the more binding one stands for the TV from here on.
        let hedged;
        let request = match (request.tv_positions, request.alternative_tv_positions) {
            (Some(tv), Some(alternative)) => {
                let most_binding = self.most_binding(&request.state, tv, alternative);
                hedged = MpcRequest { tv_positions: Some(most_binding), alternative_tv_positions: None, ..*request };
                &hedged
            }
            _ => request,
        };
        let xi0 = request.state.to_vector();
        let linear = DiscreteLinearModel::around(&self.config.vehicle, &xi0, self.config.sampling_time_s());
        let previous_input = request.previous_input.unwrap_or(ControlInput::ZERO);
        let steer_bound = self.steer_bound(request.state.v);
        let with_safety = request.tv_positions.is_some();
        let mut buffers = std::mem::take(&mut self.buffers);
        match (request.tv_positions, request.linearization_points) {
            (None, _) => buffers.points.clear(),
            (Some(_), Some(p)) => refill(&mut buffers.points, p),
            (Some(tv), None) => self.default_linearization_points(&request.state, tv, &mut buffers.points),
        }

        let config = &self.config;
        let solvers = self.solvers[with_safety as usize].get_or_insert_with(|| QpSolvers::new(config, with_safety));
        let started = Instant::now();
        let passes = if with_safety { 1 + config.safety.sqp_iterations } else { 1 };
        let mut iterations = 0;
        let mut clarabel_stand_ins = 0;
        let mut interior_point_passes = 0;
        let mut best: Option<(QpOutcome, QpBackendKind)> = None;
        let mut failure = None;
        // The call's QP without safety half-planes; each pass adds its own.
        let base = MpcProblem {
            config,
            model: &linear,
            xi0,
            y_ref: request.y_ref,
            v_ref: request.v_ref,
            previous_input: [previous_input.accel, previous_input.steer],
            steer_bound,
            safety: None,
        };
        let b = &mut buffers;
        for pass in 0..passes {
            b.planes.clear();
            if let Some(tv) = request.tv_positions {
                b.planes.extend(b.points.iter().zip(tv).enumerate().map(|(k, (&point, &centre))| {
                    config.safety.ellipse_at_step(k + 1, config.sampling_time_s()).tangent_half_plane(point, centre)
                }));
            }
            let problem = MpcProblem { safety: with_safety.then_some(b.planes.as_slice()), ..base };
            let (outcome, backend, asked_clarabel) = match solvers.solve(config, &problem, pass > 0) {
                Ok(solved) => solved,
                Err(e) => {
                    self.buffers = buffers;
                    return Err(e);
                }
            };
            iterations += outcome.iterations;
            clarabel_stand_ins += asked_clarabel as u32;
            interior_point_passes += outcome.interior_point as u32;
            if outcome.convergence == QpConvergence::Failed {
                // An earlier solved pass stays the answer; without one the call falls back.
                failure = Some(outcome);
                break;
            }
            refill(&mut b.best_inputs, solvers.inputs(backend));
            best = Some((outcome, backend));
            std::mem::swap(&mut b.best_planes, &mut b.planes);
            match request.tv_positions {
                Some(tv) if pass + 1 < passes => {
                    base.rollout_into(&b.best_inputs, &mut b.plan.states);
                    b.next_points.clear();
                    b.next_points.extend(b.plan.states[1..].iter().map(|xi| [xi[0], xi[1]]));
                    car_following_points(config, &request.state, tv, &mut b.next_points);
                    std::mem::swap(&mut b.best_points, &mut b.points);
                    std::mem::swap(&mut b.points, &mut b.next_points);
                }
                _ => {
                    std::mem::swap(&mut b.best_points, &mut b.points);
                    break;
                }
            }
        }
        solution.solve_time_us = started.elapsed().as_secs_f64() * 1e6;
        solution.iterations = iterations;
        solution.clarabel_stand_ins = clarabel_stand_ins;
        solution.interior_point_passes = interior_point_passes;

        match best {
            Some((outcome, backend)) => {
                let problem = MpcProblem { safety: with_safety.then_some(b.best_planes.as_slice()), ..base };
                problem.evaluate_into(&b.best_inputs, &mut b.plan);
                let plan = &b.plan;
                solution.inputs.clear();
                solution.inputs.extend(b.best_inputs.iter().map(|&u| ControlInput::from(u)));
                solution.states.clear();
                solution.states.extend(plan.states.iter().map(VehicleState::from_vector));
                refill(&mut solution.safety_slacks, &plan.safety_slacks);
                refill(&mut solution.state_bound_slacks, &plan.bound_slacks);
                refill(&mut solution.linearization_points, &b.best_points);
                solution.status = if outcome.convergence == QpConvergence::Solved {
                    MpcStatus::Solved
                } else {
                    MpcStatus::AlmostSolved
                };
                set_text(&mut solution.solver_status, outcome.status);
                solution.backend = backend;
                solution.objective = plan.objective;
            }
            None => {
                let status = failure.map_or("Unsolved", |f| f.status);
                // Measured against the call's own constraints: the first pass's half-planes.
                let problem = MpcProblem { safety: with_safety.then_some(b.planes.as_slice()), ..base };
                self.fallback_into(&problem, request.state, &b.points, status, &mut b.plan, solution);
            }
        }
        self.buffers = buffers;
        let (shifts, braking) = match (solution.status, &self.previous_plan) {
            (MpcStatus::FallbackShiftedPlan, Some(plan)) => (plan.shifts + 1, false),
            (status, _) => (0, status == MpcStatus::FallbackBraking),
        };
        let plan = self.previous_plan.get_or_insert_with(PreviousPlan::default);
        refill(&mut plan.inputs, &solution.inputs);
        refill(&mut plan.states, &solution.states);
        (plan.shifts, plan.braking) = (shifts, braking);
        Ok(())
    }

    /// Steering bound at speed `v`: the config's, tightened by the optional lateral-acceleration limit
    /// `v^2 tan(delta) / L <= a_lat`.
    fn steer_bound(&self, v: f64) -> f64 {
        let b = &self.config.bounds;
        match b.max_lateral_accel {
            Some(a_lat) if v.abs() > 1e-3 => {
                b.steer_max.min((a_lat * self.config.vehicle.wheelbase() / (v * v)).atan())
            }
            _ => b.steer_max,
        }
    }

    /// Of the two predictions, the one that comes nearer to the EV: the smaller least ellipse value (each
    /// step's ellipse, margin included) at the EV's constant-speed positions. A whole trajectory, not a
    /// per-step mix: half-planes from two different futures would tilt in different directions.
    fn most_binding<'p>(
        &self,
        state: &VehicleState,
        tv: &'p [[f64; 2]],
        alternative: &'p [[f64; 2]],
    ) -> &'p [[f64; 2]] {
        let (safety, dt) = (&self.config.safety, self.config.sampling_time_s());
        let closest = |centres: &[[f64; 2]]| {
            centres.iter().enumerate().fold(f64::INFINITY, |m, (i, &c)| {
                m.min(safety.ellipse_at_step(i + 1, dt).value(state.constant_speed_position((i + 1) as f64 * dt), c))
            })
        };
        if closest(alternative) < closest(tv) {
            alternative
        } else {
            tv
        }
    }

    /// The linearisation points of `config`'s mode into `points` (steps `1..N`).
    fn default_linearization_points(&self, state: &VehicleState, tv: &[[f64; 2]], points: &mut Vec<[f64; 2]>) {
        let (n, dt) = (self.config.horizon, self.config.sampling_time_s());
        points.clear();
        match (&self.config.safety.linearization, &self.previous_plan) {
            (LinearizationMode::PreviousPlan, Some(plan)) if plan.shifts == 0 && !plan.braking => {
                // Previous step k + 1 is this call's step k; extrapolate the last one linearly.
                let s = &plan.states;
                points.extend((1..n).map(|k| s[k + 1].position()));
                points.push([2.0 * s[n].x - s[n - 1].x, 2.0 * s[n].y - s[n - 1].y]);
            }
            _ => {
                points.extend((1..=n).map(|k| state.constant_speed_position(k as f64 * dt)));
                car_following_points(&self.config, state, tv, points);
            }
        }
    }

    /// The previous plan shifted by one step if the last solved plan has steps left (a plan solved `j`
    /// calls ago is used `N - 1` times at most), else full braking with zero steering; states are the
    /// linearised model's rollout of those inputs, and the slacks how far they violate `problem`'s soft
    /// bounds and safety half-planes (`plan` is scratch). Fills every plan field of `solution`.
    fn fallback_into(
        &self,
        problem: &MpcProblem<'_>,
        state: VehicleState,
        linearization_points: &[[f64; 2]],
        solver_status: &str,
        plan: &mut PlanEvaluation,
        solution: &mut MpcSolution,
    ) {
        let n = self.config.horizon;
        solution.inputs.clear();
        solution.status = match &self.previous_plan {
            Some(plan) if plan.inputs.len() == n && !plan.braking && plan.shifts + 1 < n => {
                solution.inputs.extend_from_slice(&plan.inputs[1..]);
                solution.inputs.push(plan.inputs[n - 1]);
                MpcStatus::FallbackShiftedPlan
            }
            _ => {
                solution.inputs.resize(n, ControlInput::new(self.config.bounds.accel_min, 0.0));
                MpcStatus::FallbackBraking
            }
        };
        plan.states.clear();
        plan.states.push(state.to_vector());
        let mut xi = state.to_vector();
        for u in &solution.inputs {
            xi = problem.model.step(&xi, &u.to_vector());
            plan.states.push(xi);
        }
        problem.slacks_into(plan);
        solution.states.clear();
        solution.states.extend(plan.states.iter().map(VehicleState::from_vector));
        refill(&mut solution.safety_slacks, &plan.safety_slacks);
        refill(&mut solution.state_bound_slacks, &plan.bound_slacks);
        refill(&mut solution.linearization_points, linearization_points);
        set_text(&mut solution.solver_status, solver_status);
        solution.backend = self.config.solver.backend;
        solution.objective = f64::NAN;
    }
}

impl MpcRequest<'_> {
    /// The check every [`Mpc::solve`] makes first, against the `config` of the MPC it is for: a caller
    /// with many requests (a batch) runs it on all of them before solving any, so that a bad one changes
    /// no warm start.
    pub fn validate(&self, config: &MpcConfig) -> Result<(), ControllerError> {
        let (r, n) = (self, config.horizon);
        if !is_reachable(&r.state) {
            return Err(ControllerError::invalid_request(
                "state",
                format!("needs {}, got {:?}", reachable_rule(), <[f64; 4]>::from(r.state)),
            ));
        }
        if !(r.y_ref.abs() <= MAX_POSITION_M) {
            return Err(ControllerError::invalid_request(
                "y_ref",
                format!("must be finite and at most {MAX_POSITION_M:e} m in magnitude, got {}", r.y_ref),
            ));
        }
        // A reference is often a vehicle's own speed (the game's model of the other vehicle), which the
        // plant does not cap at any MPC's bound: the reachable speeds are the references' range too.
        if !(0.0..=MAX_STATE_SPEED_M_S).contains(&r.v_ref) {
            return Err(ControllerError::invalid_request(
                "v_ref",
                format!("must be in 0..={MAX_STATE_SPEED_M_S:e} m/s, got {}", r.v_ref),
            ));
        }
        for (name, points) in [
            ("tv_positions", r.tv_positions),
            ("alternative_tv_positions", r.alternative_tv_positions),
            ("linearization_points", r.linearization_points),
        ] {
            if let Some(p) = points {
                if p.len() != n {
                    return Err(ControllerError::invalid_request(
                        name,
                        format!("needs {n} points (k = 1..N), got {}", p.len()),
                    ));
                }
                if let Some(c) = p.iter().flatten().find(|c| !(c.abs() <= MAX_POSITION_M)) {
                    return Err(ControllerError::invalid_request(
                        name,
                        format!("must be finite and at most {MAX_POSITION_M:e} m in magnitude, got {c}"),
                    ));
                }
            }
        }
        if r.linearization_points.is_some() && r.tv_positions.is_none() {
            return Err(ControllerError::invalid_request("linearization_points", "only used with tv_positions"));
        }
        if r.alternative_tv_positions.is_some() && r.tv_positions.is_none() {
            return Err(ControllerError::invalid_request("alternative_tv_positions", "only used with tv_positions"));
        }
        if let Some(u) = r.previous_input {
            if !u.is_finite() {
                return Err(ControllerError::invalid_request("previous_input", "must be finite"));
            }
        }
        Ok(())
    }
}

/// With [`LinearizationMode::CarFollowing`], each in-path point of `points` (EV positions for steps 1..N)
/// replaced by [`SafetyEllipse::car_following_point`](crate::SafetyEllipse::car_following_point); other
/// modes keep `points`. The side (behind or ahead) is the one at the first prediction step for the
/// whole horizon: a faster EV's constant-speed points pass the TV, and projecting those would ask it to
/// overtake.
fn car_following_points(config: &MpcConfig, state: &VehicleState, tv: &[[f64; 2]], points: &mut [[f64; 2]]) {
    if config.safety.linearization != LinearizationMode::CarFollowing {
        return;
    }
    let behind = tv.first().is_none_or(|c| state.x <= c[0]);
    for (k, (p, &c)) in points.iter_mut().zip(tv).enumerate() {
        *p = config.safety.ellipse_at_step(k + 1, config.sampling_time_s()).car_following_point(*p, c, behind);
    }
}

/// `buffer` holding a copy of `values`, in its own memory where that is large enough.
fn refill<T: Copy>(buffer: &mut Vec<T>, values: &[T]) {
    buffer.clear();
    buffer.extend_from_slice(values);
}

/// `text` holding `value`, in its own memory where that is large enough.
fn set_text(text: &mut String, value: &str) {
    text.clear();
    text.push_str(value);
}

#[cfg(test)]
mod tests;
