//! The environment crate's errors: config fields, invalid actions, episode state and driver failures.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum EnvError {
    /// A configuration value out of range; `field` is its dotted path (e.g. `ev_mpc.horizon`), under
    /// `state` for a snapshot's (`state.version`).
    #[error("{}", config_message(field, reason))]
    Config { field: String, reason: String },
    /// A caller-supplied action that cannot be applied (NaN, missing for an externally driven vehicle).
    #[error("invalid action for the {vehicle}: {reason}")]
    InvalidAction { vehicle: String, reason: String },
    /// `step` called before `reset`, after the episode ended, or on a batch whose last step or reset failed.
    #[error("{0}")]
    State(String),
    /// The thread pool cannot serve this process (an invalid setting, or a fork after it was built).
    #[error("{0}")]
    ThreadPool(crate::threads::PoolError),
    /// A driver that failed; `origin` is the error its predictor raised, if any.
    #[error("{vehicle} driver failed: {reason}")]
    Driver { vehicle: String, reason: String, origin: Option<predictor::ErrorOrigin> },
}

/// A config error's text: a snapshot's says so, in the words the Python forms' own snapshot checks use.
fn config_message(field: &str, reason: &str) -> String {
    match field.strip_prefix("state") {
        Some("") => format!("invalid environment state: {reason}"),
        Some(path) if path.starts_with('.') => format!("invalid environment state field `{field}`: {reason}"),
        _ => format!("invalid config field `{field}`: {reason}"),
    }
}

impl EnvError {
    pub fn config(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Config { field: field.into(), reason: reason.into() }
    }

    /// The driver of `vehicle` failed for `reason`.
    pub fn driver(vehicle: impl Into<String>, reason: impl ToString) -> Self {
        Self::Driver { vehicle: vehicle.into(), reason: reason.to_string(), origin: None }
    }

    /// The driver of `vehicle` failed because its predictor did (`e`, whose origin is kept).
    pub fn predictor_failed(vehicle: impl Into<String>, e: &predictor::PredictorError) -> Self {
        Self::Driver { vehicle: vehicle.into(), reason: e.to_string(), origin: e.origin().cloned() }
    }

    /// The error of sub-environment `index` of a batch, `note` appended to its reason (kind kept, so a
    /// driver failure is still one).
    pub fn in_environment(self, index: usize, note: &str) -> Self {
        match self {
            Self::Config { .. } => self.map_reason(|reason| format!("{reason} (environment {index}; {note})")),
            Self::State(_) => self.map_reason(|reason| format!("environment {index}: {reason}; {note}")),
            Self::InvalidAction { vehicle, reason } => Self::InvalidAction {
                vehicle: format!("{vehicle} of environment {index}"),
                reason: format!("{reason}; {note}"),
            },
            Self::Driver { vehicle, reason, origin } => Self::Driver {
                vehicle: format!("environment {index}'s {vehicle}"),
                reason: format!("{reason}; {note}"),
                origin,
            },
            Self::ThreadPool(_) => self,
        }
    }

    /// This error with `note` (where it happened) appended to its reason; the kind is kept.
    pub fn noting(self, note: &str) -> Self {
        self.map_reason(|reason| format!("{reason} ({note})"))
    }

    fn map_reason(self, change: impl FnOnce(String) -> String) -> Self {
        match self {
            Self::Config { field, reason } => Self::Config { field, reason: change(reason) },
            Self::InvalidAction { vehicle, reason } => Self::InvalidAction { vehicle, reason: change(reason) },
            Self::State(reason) => Self::State(change(reason)),
            Self::Driver { vehicle, reason, origin } => Self::Driver { vehicle, reason: change(reason), origin },
            Self::ThreadPool(_) => self,
        }
    }

    /// A config error of a nested config re-rooted under its field `prefix` (e.g. `sim`); other errors
    /// unchanged.
    pub fn under(self, prefix: &str) -> Self {
        match self {
            Self::Config { field, reason } => Self::Config { field: format!("{prefix}.{field}"), reason },
            other => other,
        }
    }

    /// Re-roots a controller config error under `prefix` (e.g. `ev_mpc`).
    pub fn from_controller_config(prefix: &str, e: controller::ConfigError) -> Self {
        Self::from(e).under(prefix)
    }
}

/// A failed shared range check ([`controller::validation`]) keeps its field path.
impl From<controller::ConfigError> for EnvError {
    fn from(e: controller::ConfigError) -> Self {
        Self::config(e.field, e.reason)
    }
}
