//! Prediction accuracy on a data set: RMSE over all coordinates (the paper's element-wise definition),
//! per sample, and at given horizons, for the GRU and the constant-velocity baseline.

use serde::{Deserialize, Serialize};

use crate::dataset::Dataset;
use crate::error::PredictorError;
use crate::gru::{constant_velocity_extension, GruPredictor};

/// Element-wise RMSEs in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccuracyReport {
    /// Over every sample, future point and coordinate.
    pub rmse: f64,
    /// One value per sample.
    pub rmse_per_sample: Vec<f64>,
    /// At 1 s, 2 s and 3 s ahead (future points 10, 20, 30).
    pub rmse_at_s: [f64; 3],
}

impl AccuracyReport {
    /// From predictions and targets, both `samples x future x 2` flat (calibrated or absolute alike).
    pub fn from_errors(predictions: &[f32], targets: &[f32], future_len: usize, dt_s: f64) -> Self {
        let per = 2 * future_len;
        let n = targets.len() / per;
        let sq = |i: usize| ((predictions[i] - targets[i]) as f64).powi(2);
        let rmse_per_sample: Vec<f64> =
            (0..n).map(|s| ((s * per..(s + 1) * per).map(sq).sum::<f64>() / per as f64).sqrt()).collect();
        let rmse = ((0..n * per).map(sq).sum::<f64>() / (n * per).max(1) as f64).sqrt();
        let at = |seconds: f64| {
            let k = ((seconds / dt_s).round() as usize).clamp(1, future_len) - 1;
            ((0..n).map(|s| sq(s * per + 2 * k) + sq(s * per + 2 * k + 1)).sum::<f64>() / (2 * n).max(1) as f64).sqrt()
        };
        Self { rmse, rmse_per_sample, rmse_at_s: [at(1.0), at(2.0), at(3.0)] }
    }
}

/// The GRU's calibrated predictions for every sample of `data`, flat like `data.futures`.
pub fn gru_predictions(predictor: &GruPredictor, data: &Dataset) -> Result<Vec<f32>, PredictorError> {
    let m = data.spec.history;
    let histories: Vec<Vec<[f32; 2]>> =
        (0..data.len()).map(|i| data.history(i).chunks_exact(2).map(|c| [c[0], c[1]]).collect()).collect();
    let mut out = Vec::with_capacity(data.futures.len());
    for (chunk, lane_centers) in histories.chunks(256).zip(data.lane_centers.chunks(256)) {
        let refs: Vec<&[[f32; 2]]> = chunk.iter().map(|h| &h[h.len() - m..]).collect();
        for future in predictor.forward_calibrated(&refs, lane_centers)? {
            out.extend(future.iter().flatten());
        }
    }
    Ok(out)
}

/// Constant-velocity extrapolation of each history's last step, flat like `data.futures`.
pub fn constant_velocity_predictions(data: &Dataset) -> Vec<f32> {
    (0..data.len()).flat_map(|i| constant_velocity_extension(data.history(i), data.spec.future)).collect()
}
