//! Drivers decide a vehicle's input each control period. The simulation owns one per vehicle (or none,
//! when the caller supplies the vehicle's actions), so scripted, MPC and learned drivers are interchangeable.

mod constant_speed;
mod game;
mod kind;
mod mpc_driver;
mod reactive;
mod registry;
mod scripted_lane_change;

pub use constant_speed::ConstantSpeedDriver;
pub use game::{GameConfig, GameMpcDriver, GameStats, MAX_GAME_ROUNDS};
pub(crate) use kind::check_gru_histories;
pub use kind::DriverKind;
pub use mpc_driver::MpcDriver;
pub use reactive::{LaneChangePhase, ReactiveConfig, ReactiveMpcDriver};
pub use registry::{DriverFactory, DriverName, DriverRegistry, MAX_DRIVER_NAME_CHARS};
pub use scripted_lane_change::ScriptedLaneChangeDriver;

use controller::{ControlInput, MpcSolution, MpcState, MpcStatus, QpBackendKind, VehicleState};
use predictor::PredictionRequest;
use serde::{Deserialize, Serialize};

use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::DrivingTask;

/// What a driver observes when it acts.
#[derive(Debug, Clone, Copy)]
pub struct DriverContext<'a> {
    /// Time since reset, seconds.
    pub time_s: f64,
    /// The driven vehicle's state.
    pub own: VehicleState,
    /// The other vehicle's state.
    pub other: VehicleState,
    /// The other vehicle's recent positions `[x, y]` (metres), `history_dt_s` apart, oldest first, the
    /// last one current. Before the episode the vehicles are assumed to have driven straight at constant
    /// speed, so the history is full from the first step.
    pub other_history: &'a [[f64; 2]],
    /// The driven vehicle's own recent positions, spaced and ordered like `other_history`.
    pub own_history: &'a [[f64; 2]],
    pub history_dt_s: f64,
    /// The other vehicle's true positions at the next control periods, if this driver asked for them
    /// ([`Driver::other_future_steps`]) and the other vehicle has a driver.
    pub other_future: Option<&'a [[f64; 2]]>,
    /// The input applied during the last control period.
    pub previous_input: ControlInput,
    pub road: &'a Road,
}

/// What an MPC driver's call did: the solver's statistics, and the decisions of the drivers that decide
/// more than the input (a game driver's best response, a reactive driver's lane change). Serialised by
/// hand: JSON leaves `game` and `lane_change` out when they are `None` (records of the other drivers stay
/// as they were), binary formats always write them (their structs have no optional fields). Equal when
/// what serialisation keeps is: two runs of one episode have equal records, whatever their wall-clock
/// times.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct MpcStats {
    pub status: MpcStatus,
    /// The QP backend whose plan was applied (clarabel when it stood in for the condensed backend).
    pub backend: QpBackendKind,
    /// QP passes the configured backend did not solve and clarabel was asked to.
    #[serde(alias = "clarabel_fallbacks")]
    pub clarabel_stand_ins: u32,
    pub iterations: u32,
    /// Data update + solve, microseconds. Wall-clock, so it is not serialised: trajectories stay
    /// byte-for-byte reproducible.
    #[serde(skip)]
    pub solve_time_us: f64,
    /// QP passes that reached the condensed backend's interior point (see
    /// [`MpcSolution::interior_point_passes`]). A solver statistic like the time: not serialised, so
    /// records stay as they were.
    #[serde(skip)]
    pub interior_point_passes: u32,
    /// Largest safety slack of the plan (ellipse-value units; 0 without safety constraint).
    pub max_safety_slack: f64,
    /// The iterated best response of a game driver (`None` for the other drivers).
    #[serde(default)]
    pub game: Option<GameStats>,
    /// Where a reactive driver's lane change stands after this step (`None` for the other drivers).
    #[serde(default)]
    pub lane_change: Option<LaneChangePhase>,
}

impl PartialEq for MpcStats {
    fn eq(&self, other: &Self) -> bool {
        let serialised = |m: &Self| {
            (m.status, m.backend, m.clarabel_stand_ins, m.iterations, m.max_safety_slack, m.game, m.lane_change)
        };
        serialised(self) == serialised(other)
    }
}

impl Serialize for MpcStats {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let binary = !serializer.is_human_readable();
        let write_game = self.game.is_some() || binary;
        let write_lane_change = self.lane_change.is_some() || binary;
        let mut s =
            serializer.serialize_struct("MpcStats", 5 + usize::from(write_game) + usize::from(write_lane_change))?;
        s.serialize_field("status", &self.status)?;
        s.serialize_field("backend", &self.backend)?;
        s.serialize_field("clarabel_stand_ins", &self.clarabel_stand_ins)?;
        s.serialize_field("iterations", &self.iterations)?;
        s.serialize_field("max_safety_slack", &self.max_safety_slack)?;
        if write_game {
            s.serialize_field("game", &self.game)?;
        } else {
            s.skip_field("game")?;
        }
        if write_lane_change {
            s.serialize_field("lane_change", &self.lane_change)?;
        } else {
            s.skip_field("lane_change")?;
        }
        s.end()
    }
}

impl MpcStats {
    pub fn from_solution(s: &MpcSolution) -> Self {
        Self {
            status: s.status,
            backend: s.backend,
            clarabel_stand_ins: s.clarabel_stand_ins,
            iterations: s.iterations,
            solve_time_us: s.solve_time_us,
            interior_point_passes: s.interior_point_passes,
            max_safety_slack: s.max_safety_slack(),
            game: None,
            lane_change: None,
        }
    }
}

/// A driver's output for one control period.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DriverDecision {
    pub input: ControlInput,
    pub mpc: Option<MpcStats>,
    /// The other vehicle's predicted positions at the next control periods, if the driver predicts them.
    pub predicted_other: Option<Vec<[f64; 2]>>,
}

impl DriverDecision {
    pub fn input(input: ControlInput) -> Self {
        Self { input, ..Self::default() }
    }
}

/// A vehicle's decision maker. Implement it for scripted or learned controllers (see
/// `env/examples/custom_driver.rs`).
pub trait Driver: Send {
    /// Short identifier used in results.
    fn name(&self) -> &str;

    /// Starts an episode with `task` on `road`.
    fn reset(&mut self, task: &DrivingTask, road: &Road);

    /// A new episode starts, after [`reset`](Self::reset): what the driver keeps across episodes outside
    /// its [`state`](Self::state) (a predictor's own memory) starts over. Not called when a snapshot is
    /// restored, which also resets the driver, so a restored driver continues like the original. The
    /// default does nothing, which is right for a driver whose memory is all in its state.
    fn start_episode(&mut self) -> Result<(), EnvError> {
        Ok(())
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError>;

    /// The prediction request [`act`](Self::act) would put to this driver's predictor in `ctx`, for a
    /// caller that answers many drivers' requests in one batched call and hands each its answer with
    /// [`supply_prediction`](Self::supply_prediction); `None` (the default) for a driver without a
    /// predictor, or one that needs the other vehicle's true future.
    fn prediction_request<'a>(&self, _ctx: &DriverContext<'a>) -> Option<PredictionRequest<'a>> {
        None
    }

    /// Gives the next [`act`](Self::act) the answer to [`prediction_request`](Self::prediction_request)
    /// in `ctx`, so that it does not call its predictor; an act in another context ignores it. Answers
    /// must be exactly what the predictor would have returned. The default, for drivers that make no
    /// request, is an error.
    fn supply_prediction(&mut self, _ctx: &DriverContext<'_>, _positions: Vec<[f64; 2]>) -> Result<(), EnvError> {
        Err(EnvError::State(format!("driver {} makes no prediction request", self.name())))
    }

    /// Whether [`act`](Self::act) reads nothing of the other vehicle (its state, history, future) nor
    /// its own vehicle's history: its decision then follows from its own state, previous input, the
    /// clock, the road and its internal state alone, so a look-ahead of this driver does not depend on
    /// where the other vehicle is frozen, and the simulation reuses it from one period to the next.
    /// `false` (the default) is always correct.
    fn reads_only_own_vehicle(&self) -> bool {
        false
    }

    /// How many future control periods of the other vehicle's true trajectory this driver needs in
    /// [`DriverContext::other_future`] (0 = none; only oracle-style drivers ask).
    fn other_future_steps(&self) -> usize {
        0
    }

    /// A copy in the same internal state, used to simulate a driver ahead (oracle predictions).
    fn clone_box(&self) -> Box<dyn Driver>;

    /// The sampling time its plans assume, seconds (an MPC's `T`), if it plans: a simulation refuses a
    /// driver whose `T` is not its control period (build MPC drivers from [`SimConfig::mpc`](crate::SimConfig::mpc)).
    fn sampling_time_s(&self) -> Option<f64> {
        None
    }

    /// What this driver carries from one control period to the next beyond the task of its last
    /// [`reset`](Self::reset), for snapshots: a driver of the same config that is reset with the same task
    /// and then given this state continues exactly like this one. The default, [`DriverState::Stateless`],
    /// is right for a driver whose decisions depend only on its task and the context; a driver that
    /// remembers anything else must override both methods ([`DriverState::Custom`] carries its own
    /// encoding), or its snapshots restore it as just reset. A copy made with `clone` needs neither.
    fn state(&self) -> DriverState {
        DriverState::Stateless
    }

    /// Puts back what [`state`](Self::state) returned, after a [`reset`](Self::reset) with the same task;
    /// an error, naming what does not fit, for another driver's state.
    fn set_state(&mut self, state: &DriverState) -> Result<(), EnvError> {
        match state {
            DriverState::Stateless => Ok(()),
            other => Err(state_mismatch(self.name(), "stateless", other)),
        }
    }
}

/// A driver's state between control periods ([`Driver::state`]), serialisable for snapshots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriverState {
    /// Nothing beyond the task given at reset.
    Stateless,
    /// An MPC driver: its current task (reactive and meta-action drivers change it) and the MPC's plan and
    /// warm starts.
    Mpc { task: Option<DrivingTask>, mpc: MpcState },
    /// The scripted lane change: `(x0, xT)` of the manoeuvre once it has started, metres.
    Scripted { manoeuvre: Option<(f64, f64)> },
    /// The reactive driver: the lane it tracks and its MPC driver's state.
    Reactive { reference_lane: usize, mpc: Box<DriverState> },
    /// The game driver: both MPCs and the other vehicle's last plan.
    Game { own: MpcState, other: MpcState, other_plan: Vec<[f64; 2]> },
    /// A driver of your own: its memory in an encoding of its choice (`serde_json::to_vec` of a struct,
    /// say), handed back to its [`Driver::set_state`] as it was written.
    Custom(Vec<u8>),
}

impl DriverState {
    fn kind(&self) -> &'static str {
        match self {
            Self::Stateless => "stateless",
            Self::Mpc { .. } => "mpc",
            Self::Scripted { .. } => "scripted",
            Self::Reactive { .. } => "reactive",
            Self::Game { .. } => "game",
            Self::Custom(_) => "custom",
        }
    }
}

/// The error of a snapshot whose state for `driver` (which keeps a `kind` state) is another driver's.
pub(crate) fn state_mismatch(driver: &str, kind: &str, found: &DriverState) -> EnvError {
    EnvError::config(
        "state",
        format!("the {driver} driver keeps a {kind} state, the snapshot holds a {} state", found.kind()),
    )
}

/// A controller error of a restored MPC state as a snapshot error: a state that does not fit is named as
/// the snapshot field it came from (`state.previous_plan`).
pub(crate) fn mpc_state_error(e: controller::ControllerError) -> EnvError {
    match e {
        controller::ControllerError::InvalidState { field, reason } => {
            EnvError::config(format!("state.{field}"), reason)
        }
        other => EnvError::config("state", other.to_string()),
    }
}

impl Clone for Box<dyn Driver> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Proportional lane keeping shared by the simple drivers: steer towards `y_target` with zero heading.
pub(crate) fn lane_keeping_steer(own: &VehicleState, y_target: f64, steer_max: f64) -> f64 {
    // Gains in rad per metre of lateral error and rad per rad of heading error; at 20 m/s this settles
    // within a few seconds without overshooting a lane.
    let steer = -0.04 * (own.y - y_target) - 0.8 * own.psi;
    steer.clamp(-steer_max, steer_max)
}

#[cfg(test)]
mod tests {
    use controller::{MpcStatus, QpBackendKind};

    use super::{GameStats, LaneChangePhase, MpcStats};

    fn stats(game: Option<GameStats>, lane_change: Option<LaneChangePhase>) -> MpcStats {
        MpcStats {
            status: MpcStatus::Solved,
            backend: QpBackendKind::Condensed,
            clarabel_stand_ins: 0,
            iterations: 2,
            solve_time_us: 4.0,
            interior_point_passes: 0,
            max_safety_slack: 0.25,
            game,
            lane_change,
        }
    }

    #[test]
    fn json_leaves_out_the_decisions_a_driver_does_not_make_and_binary_keeps_every_field() {
        let plain = stats(None, None);
        let json = serde_json::to_value(plain).unwrap();
        assert!(json.get("game").is_none() && json.get("lane_change").is_none(), "{json}");
        let reactive = stats(None, Some(LaneChangePhase::Aborted));
        let json = serde_json::to_value(reactive).unwrap();
        assert_eq!(json["lane_change"], "aborted");
        let game = stats(Some(GameStats { rounds: 3, converged: true, residual_m: 1e-3 }), None);
        for value in [plain, reactive, game] {
            // Equal as serialisation keeps it: the wall-clock time is not.
            let from_json: MpcStats = serde_json::from_value(serde_json::to_value(value).unwrap()).unwrap();
            assert_eq!(from_json, value);
            let from_binary: MpcStats = postcard::from_bytes(&postcard::to_allocvec(&value).unwrap()).unwrap();
            assert_eq!(from_binary, value);
        }
    }
}
