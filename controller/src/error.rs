//! The controller crate's errors: bad config fields and unusable MPC requests (solver failures are statuses, not errors).

use thiserror::Error;

/// A configuration value outside its valid range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("invalid config field `{field}`: {reason}")]
pub struct ConfigError {
    /// Dotted path of the offending field, e.g. `weights.q`.
    pub field: String,
    pub reason: String,
}

impl ConfigError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }
}

/// Errors of the controller crate. Expected outcomes (an infeasible or unconverged QP) are not errors:
/// they are reported in [`crate::MpcSolution::status`] together with the fallback that was applied.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControllerError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A request value that cannot be used (NaN state, wrong number of TV positions, ...).
    #[error("invalid MPC request field `{field}`: {reason}")]
    InvalidRequest { field: String, reason: String },
    /// An [`MpcState`](crate::MpcState) that does not fit this MPC (another horizon's plan or problem).
    #[error("invalid MPC state field `{field}`: {reason}")]
    InvalidState { field: String, reason: String },
    /// clarabel refused the problem data (a bug in the QP assembly, not a user error).
    #[error("QP setup failed: {0}")]
    Solver(String),
}

impl ControllerError {
    pub fn invalid_request(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidRequest { field: field.into(), reason: reason.into() }
    }

    pub fn invalid_state(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidState { field: field.into(), reason: reason.into() }
    }
}
