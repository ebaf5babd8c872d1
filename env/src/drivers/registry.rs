//! Drivers by name: the built-in ones and drivers registered by the caller (e.g. an MPC whose predictor
//! is a Python object), so that configs, batches, evaluations, baselines and snapshots name both alike.

use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::{Driver, DriverKind};
use crate::config::SimConfig;
use crate::error::EnvError;
use crate::simulation::Role;

/// A driver as a config names it: a built-in one or one registered in a [`DriverRegistry`]. Serialised as
/// its name, so `"gru_mpc"` and a registered `"mine_mpc"` read the same in JSON.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum DriverName {
    Builtin(DriverKind),
    Registered(String),
}

impl DriverName {
    pub fn as_str(&self) -> &str {
        match self {
            Self::Builtin(kind) => kind.as_str(),
            Self::Registered(name) => name,
        }
    }

    /// The built-in driver this names, if it names one.
    pub fn kind(&self) -> Option<DriverKind> {
        match self {
            Self::Builtin(kind) => Some(*kind),
            Self::Registered(_) => None,
        }
    }

    pub fn is(&self, kind: DriverKind) -> bool {
        self.kind() == Some(kind)
    }
}

impl From<DriverKind> for DriverName {
    fn from(kind: DriverKind) -> Self {
        Self::Builtin(kind)
    }
}

impl From<String> for DriverName {
    fn from(name: String) -> Self {
        name.parse::<DriverKind>().map_or(Self::Registered(name), Self::Builtin)
    }
}

impl From<&str> for DriverName {
    fn from(name: &str) -> Self {
        Self::from(name.to_owned())
    }
}

impl From<DriverName> for String {
    fn from(name: DriverName) -> Self {
        name.as_str().to_owned()
    }
}

impl fmt::Display for DriverName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Builds a registered driver for `role`'s vehicle of a simulation with config `sim`.
pub type DriverFactory = Arc<dyn Fn(&SimConfig, Role) -> Result<Box<dyn Driver>, EnvError> + Send + Sync>;

/// Longest accepted registered name, characters (names appear in tables and file names).
pub const MAX_DRIVER_NAME_CHARS: usize = 64;

/// Drivers registered under names of their own, next to the built-in ones. Cheap to clone (factories are
/// shared), so every sub-environment of a batch and every evaluation episode builds from the same one.
#[derive(Clone, Default)]
pub struct DriverRegistry {
    entries: Vec<(String, DriverFactory)>,
}

impl fmt::Debug for DriverRegistry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl DriverRegistry {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `factory` under `name`: a name of letters, digits, `_` and `-` that is neither built in nor
    /// registered already.
    pub fn register(&mut self, name: &str, factory: DriverFactory) -> Result<(), EnvError> {
        let valid = !name.is_empty()
            && name.chars().count() <= MAX_DRIVER_NAME_CHARS
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !valid {
            return Err(EnvError::config(
                "driver name",
                format!("`{name}` must be 1..={MAX_DRIVER_NAME_CHARS} letters, digits, `_` or `-`"),
            ));
        }
        if name.parse::<DriverKind>().is_ok() || self.contains(name) {
            return Err(EnvError::config("driver name", format!("`{name}` is taken (built-in or registered twice)")));
        }
        self.entries.push((name.to_owned(), factory));
        Ok(())
    }

    /// No driver registered (only the built-in ones can be named).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn contains(&self, name: &str) -> bool {
        self.entries.iter().any(|(n, _)| n == name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    /// Checks that `name` can be built; `field` names the config field that holds it.
    pub fn check(&self, field: &str, name: &DriverName) -> Result<(), EnvError> {
        match name {
            DriverName::Builtin(_) => Ok(()),
            DriverName::Registered(n) if self.contains(n) => Ok(()),
            DriverName::Registered(n) => {
                let builtin: Vec<&str> = DriverKind::ALL.iter().map(|k| k.as_str()).collect();
                let registered: Vec<&str> = self.names().collect();
                Err(EnvError::config(
                    field,
                    format!(
                        "unknown driver `{n}`; built-in: {}; registered: {}",
                        builtin.join(", "),
                        if registered.is_empty() { "none".to_owned() } else { registered.join(", ") }
                    ),
                ))
            }
        }
    }

    /// The driver `name` for `role`'s vehicle (`None` for [`DriverKind::External`]); built-in drivers use
    /// the role's MPC config with its bounds resolved ([`SimConfig::mpc`]).
    pub fn build(
        &self,
        field: &str,
        name: &DriverName,
        sim: &SimConfig,
        role: Role,
    ) -> Result<Option<Box<dyn Driver>>, EnvError> {
        self.check(field, name)?;
        match name {
            DriverName::Builtin(kind) => kind.build(sim, role),
            DriverName::Registered(n) => {
                let (_, factory) = self.entries.iter().find(|(m, _)| m == n).expect("checked above");
                factory(sim, role).map(Some)
            }
        }
    }
}
