//! The predictor crate's errors: bad requests, weights and model files.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum PredictorError {
    /// The request lacks what this predictor needs, or holds non-finite numbers.
    #[error("invalid prediction request field `{field}`: {reason}")]
    InvalidRequest { field: String, reason: String },
    /// A network or training config that cannot be used (named by its field).
    #[error("invalid predictor config field `{field}`: {reason}")]
    InvalidConfig { field: String, reason: String },
    /// A weight file that cannot be used: corrupt, truncated, or not matching its config.
    #[error("invalid weight file: {0}")]
    Weights(String),
    /// A predictor that failed or returned an unusable prediction (the caller's own, e.g. from Python);
    /// `origin` is the error it raised, if any.
    #[error("predictor `{predictor}`: {reason}")]
    Failed { predictor: String, reason: String, origin: Option<ErrorOrigin> },
}

/// The error a caller's predictor raised (a Python exception, say), kept whole inside the errors that
/// report it, so that the boundary where it is reported can re-raise or chain it. Errors compare and
/// print by their messages, so two origins are always equal and an origin prints nothing.
#[derive(Clone)]
pub struct ErrorOrigin(pub std::sync::Arc<dyn std::error::Error + Send + Sync>);

impl PartialEq for ErrorOrigin {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for ErrorOrigin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ErrorOrigin({})", self.0)
    }
}

impl PredictorError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidRequest { field: field.into(), reason: reason.into() }
    }

    pub fn config(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidConfig { field: field.into(), reason: reason.into() }
    }

    pub fn weights(reason: impl Into<String>) -> Self {
        Self::Weights(reason.into())
    }

    pub fn failed(predictor: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Failed { predictor: predictor.into(), reason: reason.into(), origin: None }
    }

    /// [`failed`](Self::failed), keeping the error the predictor raised.
    pub fn failed_with(
        predictor: impl Into<String>,
        reason: impl Into<String>,
        origin: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        let origin = Some(ErrorOrigin(std::sync::Arc::new(origin)));
        Self::Failed { predictor: predictor.into(), reason: reason.into(), origin }
    }

    /// The error the predictor raised, for a [`Failed`](Self::Failed) one that kept it.
    pub fn origin(&self) -> Option<&ErrorOrigin> {
        match self {
            Self::Failed { origin, .. } => origin.as_ref(),
            _ => None,
        }
    }
}
