//! The built-in drivers by name (CLI, configs, Python) and how each is built from the MPC config.

use std::fmt;
use std::str::FromStr;

use predictor::{ConstantVelocity, GruPredictor, Oracle};
use serde::{Deserialize, Serialize};

use super::{ConstantSpeedDriver, Driver, GameMpcDriver, MpcDriver, ReactiveMpcDriver, ScriptedLaneChangeDriver};
use crate::config::SimConfig;
use crate::error::EnvError;
use crate::simulation::Role;

/// The built-in drivers, selectable by name (CLI, configs, Python).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriverKind {
    /// The MPC without safety constraint, following its task (the paper's TV driver).
    Mpc,
    /// MPC with the safety constraint on the shipped GRU's prediction (the paper's method).
    GruMpc,
    /// MPC with the safety constraint on the constant-velocity prediction (the conventional method).
    CvMpc,
    /// MPC with the safety constraint on the other vehicle's true future (upper bound).
    OracleMpc,
    /// A driver that reacts to the other vehicle: its planned lane change re-decided every step by a
    /// MOBIL-style criterion, its MPC's safety constraint on the constant-velocity prediction
    /// ([`crate::ReactiveConfig`]).
    ReactiveMpc,
    /// The two-player game: both vehicles' MPCs solved by iterated best response ([`crate::GameConfig`]).
    GameMpc,
    /// The paper's polynomial lane-change path, tracked with pure pursuit.
    Scripted,
    /// Constant speed, lane keeping.
    ConstantSpeed,
    /// No driver: the caller supplies every action.
    External,
}

impl DriverKind {
    pub const ALL: [DriverKind; 9] = [
        Self::Mpc,
        Self::GruMpc,
        Self::CvMpc,
        Self::OracleMpc,
        Self::ReactiveMpc,
        Self::GameMpc,
        Self::Scripted,
        Self::ConstantSpeed,
        Self::External,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Mpc => "mpc",
            Self::GruMpc => "gru_mpc",
            Self::CvMpc => "cv_mpc",
            Self::OracleMpc => "oracle_mpc",
            Self::ReactiveMpc => "reactive_mpc",
            Self::GameMpc => "game_mpc",
            Self::Scripted => "scripted",
            Self::ConstantSpeed => "constant_speed",
            Self::External => "external",
        }
    }

    /// Whether the safety hedges of the vehicle's MPC config (`safety.onset_hedge`,
    /// `safety.prediction_margin` of `ev_mpc` / `tv_mpc`) change this driver: the MPC drivers with a
    /// safety constraint, but `reactive_mpc`, which plans with its own `reactive.mpc` whichever vehicle
    /// it drives.
    pub fn reads_safety_hedges(&self) -> bool {
        matches!(self, Self::GruMpc | Self::CvMpc | Self::OracleMpc | Self::GameMpc)
    }

    /// Builds the driver for `role`'s vehicle of a simulation with config `sim` (`None` for
    /// [`DriverKind::External`]): MPC drivers use the role's MPC config with its bounds resolved
    /// ([`SimConfig::mpc`]).
    pub fn build(&self, sim: &SimConfig, role: Role) -> Result<Option<Box<dyn Driver>>, EnvError> {
        let mpc = sim.mpc(role);
        let steer_max = mpc.bounds.steer_max;
        Ok(Some(match self {
            Self::Mpc => Box::new(MpcDriver::new(mpc)?),
            // Named by their kind: the name a config, a result row and a record give is this one.
            Self::GruMpc => {
                check_gru_histories(sim)?;
                Box::new(MpcDriver::named(self.as_str(), mpc, Box::new(GruPredictor::shipped()))?)
            }
            Self::CvMpc => Box::new(MpcDriver::named(self.as_str(), mpc, Box::new(ConstantVelocity))?),
            Self::OracleMpc => Box::new(MpcDriver::named(self.as_str(), mpc, Box::new(Oracle))?),
            Self::ReactiveMpc => Box::new(ReactiveMpcDriver::new(sim)?),
            Self::GameMpc => Box::new(GameMpcDriver::for_role(sim, role)?),
            Self::Scripted => Box::new(ScriptedLaneChangeDriver::new(sim.vehicle, steer_max)),
            Self::ConstantSpeed => Box::new(ConstantSpeedDriver::new(steer_max)),
            Self::External => return Ok(None),
        }))
    }
}

/// `sim`'s histories are what the shipped GRU reads ([`GruPredictor::check_histories`]); an error names the
/// `SimConfig` field.
pub(crate) fn check_gru_histories(sim: &SimConfig) -> Result<(), EnvError> {
    GruPredictor::shipped().check_histories(sim.history_len, sim.history_dt_s).map_err(|e| match e {
        predictor::PredictorError::InvalidRequest { field, reason } => {
            EnvError::config(field, format!("the shipped GRU: {reason}"))
        }
        other => EnvError::config("history_len", other.to_string()),
    })
}

impl fmt::Display for DriverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for DriverKind {
    type Err = EnvError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|k| k.as_str() == s).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|k| k.as_str()).collect();
            EnvError::config("driver", format!("unknown driver `{s}`; expected one of {}", names.join(", ")))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::DriverKind;
    use crate::{Role, SimConfig};

    /// Its index in [`DriverKind::ALL`]. The match is exhaustive, so a new kind does not compile until it
    /// is given an index here, which is the reminder to list it in `ALL` (whose order the test checks).
    fn position(kind: DriverKind) -> usize {
        match kind {
            DriverKind::Mpc => 0,
            DriverKind::GruMpc => 1,
            DriverKind::CvMpc => 2,
            DriverKind::OracleMpc => 3,
            DriverKind::ReactiveMpc => 4,
            DriverKind::GameMpc => 5,
            DriverKind::Scripted => 6,
            DriverKind::ConstantSpeed => 7,
            DriverKind::External => 8,
        }
    }

    #[test]
    fn every_kind_is_listed_once_and_its_driver_bears_its_name() {
        for (i, kind) in DriverKind::ALL.into_iter().enumerate() {
            assert_eq!(position(kind), i, "{kind} listed out of place");
            assert_eq!(kind.as_str().parse::<DriverKind>().unwrap(), kind);
            let config = SimConfig::default();
            match kind.build(&config, Role::Tv).unwrap() {
                Some(driver) => assert_eq!(driver.name(), kind.as_str()),
                None => assert_eq!(kind, DriverKind::External),
            }
        }
    }
}
