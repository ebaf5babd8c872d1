//! The predictor crate's errors: bad requests, weights and model files.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum PredictorError {
    /// The request lacks what this predictor needs, or holds non-finite numbers.
    #[error("invalid prediction request field `{field}`: {reason}")]
    InvalidRequest { field: String, reason: String },
    /// A weight file that cannot be used: corrupt, truncated, or not matching its config.
    #[error("invalid weight file: {0}")]
    Weights(String),
    /// A predictor that failed or returned an unusable prediction (the caller's own, e.g. from Python).
    #[error("predictor `{predictor}`: {reason}")]
    Failed { predictor: String, reason: String },
}

impl PredictorError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidRequest { field: field.into(), reason: reason.into() }
    }

    pub fn weights(reason: impl Into<String>) -> Self {
        Self::Weights(reason.into())
    }

    pub fn failed(predictor: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Failed { predictor: predictor.into(), reason: reason.into() }
    }
}
