//! The simulation seen by learning agents (the Gymnasium / PettingZoo / SB3 environments): one or both
//! vehicles controlled through normalised actions, ego-centric observations, rewards from the MPC's
//! stage cost, termination, and batches with autoreset.

mod batch;
mod config;
mod environment;
mod meta;
mod observation;
mod render;
mod snapshot_bytes;

pub use batch::{AutoresetMode, BatchAgentEnv, BatchSnapshot, BatchStep, SlotSnapshot, MAX_NUM_ENVS};
pub use config::{
    AgentEnvConfig, InfoLevel, ObservationConfig, RewardConfig, DEFAULT_EPISODE_STEPS, MAX_EPISODE_STEPS,
};
pub use environment::{
    AgentEnv, AgentEnvSnapshot, AgentStep, BaselineInput, BaselineSnapshot, StepInfo, SNAPSHOT_VERSION,
};
pub use meta::{ActionKind, MetaController, META_ACTIONS, META_SPEED_STEP_M_S};
pub use observation::ObservationLayout;
pub use render::{render_rgb, DEFAULT_RENDER_SIZE, MAX_RENDER_SIDE, MIN_RENDER_SIDE};
pub use snapshot_bytes::{misread_json, SnapshotKind};
