//! The agent environment's config: which vehicles the agents drive, the other drivers, observations, actions, reward, episode length.

use controller::validation::{require_at_most, require_non_negative};
use serde::{Deserialize, Serialize};

use super::meta::ActionKind;
use crate::config::SimConfig;
use crate::drivers::{DriverKind, DriverName};
use crate::error::EnvError;
use crate::simulation::Role;

/// Optional observation blocks beyond the kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// Append the other vehicle's last 30 positions (0.1 s apart) relative to the agent's vehicle.
    pub history: bool,
    /// Append the shipped GRU's prediction of the other vehicle 1..10 control periods ahead (10 points
    /// whatever the MPC horizon).
    pub prediction: bool,
}

/// `reward = -scale * stage_cost - collision_penalty * collided - off_road_penalty * off_road`, with the
/// stage cost `||xi - xi_ref||_Q^2 + ||u||_R^2` of the agent's vehicle (its MPC config's `Q` and `R`, its
/// task's lane and speed as reference).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Default 0.01: the stage cost of 5 m/s below the reference speed (25) becomes -0.25 per step.
    pub scale: f64,
    /// Default 100: larger than the stage costs a poor but surviving driver accumulates over an episode,
    /// so that ending an episode early never pays (a penalty below them teaches an agent to crash at once).
    pub collision_penalty: f64,
    /// Default 100, for the same reason.
    pub off_road_penalty: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self { scale: 0.01, collision_penalty: 100.0, off_road_penalty: 100.0 }
    }
}

/// How much a step reports in its `info`: training loops rarely read more than the episode's outcome, and
/// the full record costs more to hand to Python than the step itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InfoLevel {
    /// Every field of the step's record: states, inputs, distances, stage costs, MPC statistics.
    #[default]
    Full,
    /// The outcome flags only (`collision`, `ev_off_road`, `tv_off_road`).
    Minimal,
}

/// Longest accepted episode, control periods: an episode's record grows with its steps, so this bounds
/// its memory.
pub const MAX_EPISODE_STEPS: usize = 100_000;

/// Control periods an episode lasts unless configured otherwise: the paper's 10 s at its 0.2 s period.
/// The evaluations' default episode length too, so that a learned agent and its baselines run as long.
pub const DEFAULT_EPISODE_STEPS: usize = 50;

/// Largest reward scale or penalty: with it and the bounded states and cost weights, every reward is
/// finite (Gymnasium's checker and every learner need that).
pub const MAX_REWARD_WEIGHT: f64 = 1e9;

/// Everything about an agent environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentEnvConfig {
    /// Vehicles controlled by the caller, in action order: `[ev]` (default), `[tv]`, or `[ev, tv]`.
    pub agents: Vec<Role>,
    /// Driver of the EV when the agents do not include it: a built-in name or a registered driver's.
    /// Default: the GRU-MPC baseline.
    pub ev_driver: DriverName,
    /// Driver of the TV when the agents do not include it. Default: the paper's lane-changing MPC.
    pub tv_driver: DriverName,
    pub observation: ObservationConfig,
    /// `continuous` (normalised inputs, default) or `meta` (references executed by the vehicle's MPC).
    pub action: ActionKind,
    pub reward: RewardConfig,
    /// Control periods after which an episode is truncated, in every form (the step count is part of the
    /// environment's state, so a restored copy truncates at the same step). Default 50 = 10 s.
    pub max_episode_steps: usize,
    /// What a step's `info` holds (`full` by default).
    pub info: InfoLevel,
    pub sim: SimConfig,
}

impl Default for AgentEnvConfig {
    fn default() -> Self {
        Self {
            agents: vec![Role::Ev],
            ev_driver: DriverKind::GruMpc.into(),
            tv_driver: DriverKind::Mpc.into(),
            observation: ObservationConfig::default(),
            action: ActionKind::default(),
            reward: RewardConfig::default(),
            max_episode_steps: DEFAULT_EPISODE_STEPS,
            info: InfoLevel::Full,
            sim: SimConfig::default(),
        }
    }
}

impl AgentEnvConfig {
    pub fn validate(&self) -> Result<(), EnvError> {
        if self.agents.is_empty()
            || self.agents.len() > 2
            || (self.agents.len() == 2 && self.agents[0] == self.agents[1])
        {
            return Err(EnvError::config("agents", "must be [\"ev\"], [\"tv\"] or [\"ev\", \"tv\"]"));
        }
        for (field, name, role) in [("ev_driver", &self.ev_driver, Role::Ev), ("tv_driver", &self.tv_driver, Role::Tv)]
        {
            if name.is(DriverKind::External) && !self.agents.contains(&role) {
                return Err(EnvError::config(field, "`external` needs the vehicle to be an agent"));
            }
        }
        let r = &self.reward;
        for (field, v) in [
            ("reward.scale", r.scale),
            ("reward.collision_penalty", r.collision_penalty),
            ("reward.off_road_penalty", r.off_road_penalty),
        ] {
            require_non_negative(field, v)?;
            require_at_most(field, v, MAX_REWARD_WEIGHT)?;
        }
        if self.max_episode_steps == 0 || self.max_episode_steps > MAX_EPISODE_STEPS {
            return Err(EnvError::config(
                "max_episode_steps",
                format!("must be in 1..={MAX_EPISODE_STEPS}, got {}", self.max_episode_steps),
            ));
        }
        self.sim.validate().map_err(|e| e.under("sim"))?;
        // The shipped GRU reads histories of its length and spacing (GRU-MPC, predictions, meta-actions):
        // checked here, not at the first prediction.
        let driven_by_gru = |name: &DriverName, role: Role| name.is(DriverKind::GruMpc) && !self.agents.contains(&role);
        let uses_gru = driven_by_gru(&self.ev_driver, Role::Ev)
            || driven_by_gru(&self.tv_driver, Role::Tv)
            || self.observation.prediction
            || self.action == ActionKind::Meta;
        if uses_gru {
            crate::drivers::check_gru_histories(&self.sim).map_err(|e| e.under("sim"))?;
        }
        Ok(())
    }
}
