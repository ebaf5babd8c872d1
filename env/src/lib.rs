//! # lanechange-env
//!
//! A two-vehicle highway lane-change simulation in the setting of Dang et al. 2023: a straight 3-lane road,
//! an ego vehicle (EV) and a target vehicle (TV), each moved by the nonlinear kinematic bicycle model
//! (RK4, 0.05 s) with inputs held for the 0.2 s control period, and each decided by a [`Driver`]: the
//! paper's MPCs, scripted drivers, or the caller's own actions.
//!
//! - [`Simulation`]: `reset(seed)` / `reset_to(scenario)` and `step(ev_input, tv_input)`, where `None`
//!   lets the vehicle's driver act;
//! - [`rollout`] collects a whole episode as a serde [`Trajectory`];
//! - [`agent::BatchAgentEnv`] steps many environments in parallel (rayon), with Gymnasium's or SB3's autoreset;
//! - [`threads::configure_global_pool`] pins the process's rayon workers one per CPU (entry points call it).

pub mod agent;
mod config;
mod drivers;
mod error;
pub mod evaluation;
mod geometry;
mod recording;
mod road;
mod scenario;
mod simulation;
pub mod threads;
mod trajectory;

pub use config::{mpc_config_or_preset, plain_parse_error, SimConfig, MAX_SUBSTEPS_PER_PERIOD};
pub use drivers::{
    ConstantSpeedDriver, Driver, DriverContext, DriverDecision, DriverFactory, DriverKind, DriverName, DriverRegistry,
    DriverState, GameConfig, GameMpcDriver, GameStats, LaneChangePhase, MpcDriver, MpcStats, ReactiveConfig,
    ReactiveMpcDriver, ScriptedLaneChangeDriver, MAX_DRIVER_NAME_CHARS, MAX_GAME_ROUNDS,
};
pub use error::EnvError;
pub use geometry::{rectangle_distance, rectangles_overlap, Footprint};
pub use recording::record_tv_trajectories;
pub use road::Road;
pub use scenario::{first_control_step_at_or_after, DrivingTask, GapAcceptance, Scenario, ScenarioDistribution};
pub use simulation::{RngState, Role, Simulation, SimulationSnapshot, StepRecord, VehicleSnapshot};
pub use trajectory::{rollout, rollout_until, rollout_with, Trajectory};

/// Re-exported so users of the env need not depend on the other crates for the basic types.
pub use controller::{ControlInput, MpcConfig, VehicleState};
