use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum PredictorError {
    /// The request lacks what this predictor needs, or holds non-finite numbers.
    #[error("invalid prediction request field `{field}`: {reason}")]
    InvalidRequest { field: String, reason: String },
}

impl PredictorError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidRequest { field: field.into(), reason: reason.into() }
    }
}
