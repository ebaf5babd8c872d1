//! Evaluation metrics of episodes and their summary per driver (the baseline study): safety, speed,
//! comfort, solve times and the EV predictor's accuracy. Shared by the CLI, the Python evaluation and
//! the stable-baselines3 comparison, so every driver is measured the same way.

mod episode;
mod prediction_errors;
mod runner;
mod summary;
mod tables;

pub use episode::EpisodeMetrics;
pub use prediction_errors::{PredictionErrorSums, PredictionPhase};
pub use runner::{check_evaluated_driver, BatchAnswer, Evaluation, MAX_EPISODES};
pub use summary::{DriverSummary, SUMMARY_COLUMNS};
pub use tables::{aligned_table, summaries_csv, summaries_markdown, summaries_terminal};

/// JSON has no NaN: undefined metrics are written as `null` and read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Within this of the reference speed the EV counts as recovered, metres per second.
pub const RECOVERY_TOLERANCE_M_S: f64 = 0.5;

/// Horizons at which the EV driver's TV predictions are scored, seconds ahead.
pub const PREDICTION_HORIZONS_S: [f64; 3] = [0.5, 1.0, 2.0];

pub(crate) fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v.into_iter().fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}
