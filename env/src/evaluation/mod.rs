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
pub use summary::{summary_columns, DriverSummary};
pub use tables::{
    aligned_table, csv_table, fixed_or_dash, markdown_table, summaries_csv, summaries_json, summaries_markdown,
    summaries_terminal, SummaryJson,
};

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

/// The EV drivers an evaluation compares unless told otherwise (the paper's study): the GRU-MPC, the
/// MPC on constant-velocity and on true (oracle) predictions, and the MPC without safety constraint.
pub const BASELINE_EV_DRIVERS: [crate::DriverKind; 4] =
    [crate::DriverKind::GruMpc, crate::DriverKind::CvMpc, crate::DriverKind::OracleMpc, crate::DriverKind::Mpc];

/// Within this of the reference speed the EV counts as recovered, metres per second.
pub const RECOVERY_TOLERANCE_M_S: f64 = 0.5;

/// Horizons at which the EV driver's TV predictions are scored, seconds ahead.
pub const PREDICTION_HORIZONS_S: [f64; 3] = [0.5, 1.0, 2.0];

/// The arithmetic mean; NaN of nothing.
pub fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v.into_iter().fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// The nearest-rank `q`-quantile (`0 < q <= 1`): the smallest value with at least a share `q` of the values
/// at or below it, so that a p99 is a value that was observed. NaN of nothing. The one definition of a
/// percentile that the summaries and `lanechange bench` report.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    percentile_of_sorted(&sorted, q)
}

/// [`percentile`] of values already in ascending order.
pub(crate) fn percentile_of_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (sorted.len() as f64 * q).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_ranks() {
        let values: Vec<f64> = (1..=200).rev().map(f64::from).collect();
        // 198 of the 200 values are at or below 198: the p99 (99 % = 198 values).
        assert_eq!(percentile(&values, 0.99), 198.0);
        assert_eq!(percentile(&values, 0.5), 100.0);
        assert_eq!(percentile(&values, 1.0), 200.0);
        assert_eq!(percentile(&[3.0], 0.01), 3.0);
        assert!(percentile(&[], 0.99).is_nan());
        assert_eq!(mean([1.0, 2.0, 6.0]), 3.0);
    }
}
