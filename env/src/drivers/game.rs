//! The two-player game driver (`game_mpc`): each control step, the driven vehicle's MPC and a model of
//! the other vehicle's MPC are solved by iterated best response, each against the other's current plan.

use controller::validation::{require_at_most, require_positive};
use controller::{Mpc, MpcConfig, MpcRequest, MpcSolution, VehicleState};
use predictor::{ConstantVelocity, PredictionRequest, TrajectoryPredictor};
use serde::{Deserialize, Serialize};

use super::mpc_driver::onset_hedge;
use super::{
    mpc_state_error, state_mismatch, Driver, DriverContext, DriverDecision, DriverKind, DriverState, MpcStats,
};
use crate::config::SimConfig;
use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::DrivingTask;
use crate::simulation::Role;

/// Most best-response rounds accepted per control step (each round is two MPC solves).
pub const MAX_GAME_ROUNDS: usize = 100;

/// Largest accepted convergence tolerance, metres: a tolerance of a road's length would call every first
/// round converged.
pub const MAX_GAME_TOLERANCE_M: f64 = 100.0;

/// Settings of the iterated best response (docs/interaction.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GameConfig {
    /// The MPC of a game-driven TV, and of the TV as an EV's game driver models it (the fields or a preset
    /// name). Default `"defensive"`: the vehicle's own `tv_mpc` is the paper's lane-changing TV, whose
    /// weights steer at the limit, not a player that weighs the other's plan. The EV's side of the game
    /// is always `ev_mpc`.
    #[serde(deserialize_with = "crate::config::mpc_config_or_preset")]
    pub tv_mpc: MpcConfig,
    /// Best-response rounds per control step at most. Default 5.
    pub max_rounds: usize,
    /// The plans have converged when the other vehicle's new plan moved no more than this from the plan
    /// the driven vehicle's plan of the same round answered, metres: each plan is then a best response to
    /// the other within the tolerance. Default 0.01.
    pub tolerance_m: f64,
}

impl Default for GameConfig {
    fn default() -> Self {
        Self { tv_mpc: MpcConfig::defensive(), max_rounds: 5, tolerance_m: 1e-2 }
    }
}

impl GameConfig {
    pub fn validate(&self) -> Result<(), EnvError> {
        if self.max_rounds == 0 || self.max_rounds > MAX_GAME_ROUNDS {
            return Err(EnvError::config(
                "game.max_rounds",
                format!("must be in 1..={MAX_GAME_ROUNDS}, got {}", self.max_rounds),
            ));
        }
        require_positive("game.tolerance_m", self.tolerance_m)?;
        Ok(require_at_most("game.tolerance_m", self.tolerance_m, MAX_GAME_TOLERANCE_M)?)
    }
}

/// How one control step's iterated best response ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GameStats {
    /// Best-response rounds run (each: the driven vehicle's MPC, then the other's).
    pub rounds: u32,
    /// Whether the last round's plans are mutual best responses within [`GameConfig::tolerance_m`].
    pub converged: bool,
    /// Largest distance between a planned position of the other vehicle's best response in the last round
    /// and the plan the driven vehicle answered in it, metres.
    pub residual_m: f64,
}

/// The game driver: the driven vehicle's MPC (its safety constraint on the other vehicle's plan) and a
/// model of the other vehicle as the same kind of player, an MPC with the other vehicle's config whose
/// safety constraint is on the driven vehicle's plan. The other's objective is inferred: the lane its
/// constant-velocity extrapolation reaches at the end of the horizon, at its current speed. Each round
/// answers the other's current plan with the driven vehicle's best response, then that with the other's;
/// when the other's answer is (within the tolerance) the plan the driven vehicle answered, the two plans
/// are best responses to each other and the iteration stops. The previous step's plan of the other,
/// shifted by one step, starts the next step's iteration (constant velocity at the first step). The
/// applied input is the driven vehicle's best response in the last round. A clone continues like the
/// original.
#[derive(Clone)]
pub struct GameMpcDriver {
    own: Mpc,
    other: Mpc,
    game: GameConfig,
    task: Option<DrivingTask>,
    road: Road,
    /// The previous step's plan of the other vehicle (positions at steps `1..=N`), empty before the first
    /// step.
    other_plan: Vec<[f64; 2]>,
}

impl GameMpcDriver {
    /// The game driver of `role`'s vehicle in a simulation with config `sim`: the EV plays with `ev_mpc`,
    /// the TV with `game.tv_mpc` (lateral bounds resolved on the road).
    pub fn for_role(sim: &SimConfig, role: Role) -> Result<Self, EnvError> {
        let tv = sim.resolve_mpc(sim.game.tv_mpc.clone());
        let (own, other) = match role {
            Role::Ev => (sim.mpc(Role::Ev), tv),
            Role::Tv => (tv, sim.mpc(Role::Ev)),
        };
        Self::new(own, other, sim.game.clone())
    }

    /// `own` drives the vehicle; `other` models the other vehicle (its horizon and step are set to
    /// `own`'s, so that the two plans are aligned).
    pub fn new(own: MpcConfig, mut other: MpcConfig, game: GameConfig) -> Result<Self, EnvError> {
        game.validate()?;
        other.horizon = own.horizon;
        other.dt = own.dt;
        let own = Mpc::new(own).map_err(|e| EnvError::config("mpc", e.to_string()))?;
        let other = Mpc::new(other).map_err(|e| EnvError::config("mpc", e.to_string()))?;
        Ok(Self { own, other, game, task: None, road: Road::default(), other_plan: Vec::new() })
    }

    fn failed(&self, e: impl ToString) -> EnvError {
        EnvError::driver(self.name(), e)
    }

    /// The other vehicle's inferred reference lane centre: the lane nearest to its constant-velocity
    /// position at the end of the horizon.
    fn other_reference_y(&self, other: &VehicleState, horizon_s: f64) -> f64 {
        let y_end = other.y + other.v * other.psi.sin() * horizon_s;
        self.road.lane_center(self.road.lane_of(y_end))
    }
}

/// Planned positions `p_1..p_N` of a solution.
fn positions(solution: &MpcSolution) -> Vec<[f64; 2]> {
    solution.states[1..].iter().map(|s| s.position()).collect()
}

/// `plan` one step later: the first position dropped, the last step's motion repeated at the end.
fn shifted(plan: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let n = plan.len();
    let mut out = plan[1..].to_vec();
    let last = plan[n - 1];
    let step = if n >= 2 { [last[0] - plan[n - 2][0], last[1] - plan[n - 2][1]] } else { [0.0, 0.0] };
    out.push([last[0] + step[0], last[1] + step[1]]);
    out
}

/// Largest distance between corresponding positions, metres.
fn largest_move(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).fold(0.0, f64::max)
}

impl Driver for GameMpcDriver {
    fn name(&self) -> &str {
        DriverKind::GameMpc.as_str()
    }

    fn sampling_time_s(&self) -> Option<f64> {
        Some(self.own.config().sampling_time_s())
    }

    fn reset(&mut self, task: &DrivingTask, road: &Road) {
        self.task = Some(*task);
        self.road = *road;
        self.own.reset();
        self.other.reset();
        self.other_plan.clear();
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError> {
        let task = self.task.ok_or_else(|| EnvError::State("game_mpc driver used before reset".into()))?;
        let config = self.own.config();
        let (n, dt) = (config.horizon, config.sampling_time_s());
        let hedge = onset_hedge(config, ctx).map_err(|e| self.failed(e))?;
        let mut other_plan = if self.other_plan.len() == n {
            shifted(&self.other_plan)
        } else {
            let request =
                PredictionRequest::new(ctx.other_history, ctx.history_dt_s, ctx.other.psi, ctx.other.v, n, dt);
            ConstantVelocity.predict(&request).map_err(|e| self.failed(e))?
        };
        let own_y_ref = self.road.lane_center(task.reference_lane_at(ctx.time_s));
        let other_y_ref = self.other_reference_y(&ctx.other, n as f64 * dt);
        let (mut rounds, mut residual, mut solve_time_us, mut iterations) = (0u32, f64::INFINITY, 0.0, 0u32);
        let mut applied: Option<MpcSolution> = None;
        for _ in 0..self.game.max_rounds {
            let mut own_request = MpcRequest::new(ctx.own, own_y_ref, task.reference_speed)
                .with_previous_input(ctx.previous_input)
                .with_tv_positions(&other_plan);
            if let Some(cv) = hedge.as_deref() {
                own_request = own_request.with_alternative_tv_positions(cv);
            }
            let own_solution = self.own.solve(&own_request).map_err(|e| self.failed(e))?;
            let own_next = positions(&own_solution);
            let other_request = MpcRequest::new(ctx.other, other_y_ref, ctx.other.v).with_tv_positions(&own_next);
            let other_solution = self.other.solve(&other_request).map_err(|e| self.failed(e))?;
            let other_next = positions(&other_solution);
            // `own_next` answers `other_plan`; if `other_next` (the answer to `own_next`) is `other_plan`,
            // the pair is a fixed point of the best responses.
            residual = largest_move(&other_next, &other_plan);
            rounds += 1;
            solve_time_us += own_solution.solve_time_us + other_solution.solve_time_us;
            iterations += own_solution.iterations + other_solution.iterations;
            other_plan = other_next;
            applied = Some(own_solution);
            if residual <= self.game.tolerance_m {
                break;
            }
        }
        let solution = applied.expect("max_rounds >= 1 (validated)");
        let converged = residual <= self.game.tolerance_m;
        let mut stats = MpcStats::from_solution(&solution);
        stats.solve_time_us = solve_time_us;
        stats.iterations = iterations;
        stats.game = Some(GameStats { rounds, converged, residual_m: residual });
        self.other_plan = other_plan.clone();
        Ok(DriverDecision { input: solution.first_input(), mpc: Some(stats), predicted_other: Some(other_plan) })
    }

    fn clone_box(&self) -> Box<dyn Driver> {
        Box::new(self.clone())
    }

    fn state(&self) -> DriverState {
        DriverState::Game { own: self.own.state(), other: self.other.state(), other_plan: self.other_plan.clone() }
    }

    fn set_state(&mut self, state: &DriverState) -> Result<(), EnvError> {
        match state {
            DriverState::Game { own, other, other_plan } => {
                let n = self.own.config().horizon;
                if !(other_plan.is_empty() || other_plan.len() == n) {
                    return Err(EnvError::config(
                        "state.other_plan",
                        format!("{} positions for a horizon of {n}", other_plan.len()),
                    ));
                }
                // Both checked before either changes, so a refused state leaves the driver as it was.
                let (mut own_mpc, mut other_mpc) = (self.own.clone(), self.other.clone());
                own_mpc.set_state(own).map_err(mpc_state_error)?;
                other_mpc.set_state(other).map_err(mpc_state_error)?;
                (self.own, self.other, self.other_plan) = (own_mpc, other_mpc, other_plan.clone());
                Ok(())
            }
            other => Err(state_mismatch("game_mpc", "game", other)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{largest_move, shifted};

    #[test]
    fn a_plan_shifts_by_one_step_at_its_last_velocity() {
        let plan = [[1.0, 0.0], [2.0, 0.5], [3.0, 1.0]];
        assert_eq!(shifted(&plan), vec![[2.0, 0.5], [3.0, 1.0], [4.0, 1.5]]);
        assert_eq!(largest_move(&plan, &shifted(&plan)), (1.0f64 + 0.25).sqrt());
    }
}
