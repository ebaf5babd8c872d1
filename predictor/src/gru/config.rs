//! The GRU model's config (architecture, sizes, normalisation, calibration), stored in the weights' metadata.

use serde::{Deserialize, Serialize};

use crate::dataset::Calibration;
use crate::error::PredictorError;

/// The two network variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Architecture {
    /// The paper's stack (Sec. III-B): GRU(64) + layer norm, FC(64) + ReLU, GRU(128), FC(2); the output at
    /// history step `i` is future point `i` (sequence-to-sequence with aligned lengths).
    Paper,
    /// Encoder-decoder: a GRU encoder reads the whole history, a GRU decoder (fed the encoder's final
    /// state at every step) emits the future points, FC(2) maps each to a position.
    Seq2seq,
}

/// The largest hidden size a config may have: bounds a weight file's memory (3 `H x H` matrices per
/// layer) and a prediction's work.
pub const MAX_HIDDEN: usize = 1024;

/// Everything needed to rebuild a trained network; stored in the weight file's metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GruConfig {
    pub architecture: Architecture,
    /// Hidden size of the seq2seq encoder and decoder (the paper stack's sizes are fixed: 64, 64, 128).
    pub hidden: usize,
    /// History points fed to the network (paper `M` = 30).
    pub history_len: usize,
    /// Future points predicted (30 = 3 s).
    pub future_len: usize,
    /// Spacing of history and future points, seconds (0.1).
    pub dt_s: f64,
    pub calibration: Calibration,
    /// The network predicts the deviation from constant-velocity extrapolation of the last observed step
    /// instead of the positions themselves (ours; the paper predicts positions).
    #[serde(default)]
    pub residual_over_constant_velocity: bool,
    /// The network reads the history's per-step displacements (0.1 s apart; the first repeated) instead
    /// of its positions: equivalent information once calibrated on the last point, but the onset of a
    /// manoeuvre stands out (ours; the paper reads positions).
    #[serde(default)]
    pub input_displacements: bool,
    /// The network also reads, at every history step, the lateral offset from the centre of the lane the
    /// last observed point is in (metres): calibrated on the last point, the history alone does not say
    /// where the lanes are, so it cannot know that a lane change ends at the next lane centre (ours; the
    /// paper keeps `y` absolute, which only works on the road it was trained on). Needs the road at run
    /// time ([`crate::PredictionRequest::lanes`]).
    #[serde(default)]
    pub lane_offset_input: bool,
    /// Each prediction is averaged with the mirror image of the prediction for the mirrored history
    /// (reflected about the lane centre, which maps the road's lanes onto themselves). Group averaging
    /// makes the model exactly equivariant under that reflection, whatever bias the network has: a TV
    /// driving straight along a lane is predicted to stay exactly on its line, and a lane change up is
    /// the mirror of one down. Costs one inference of twice the batch. Needs the last-point calibration
    /// (ours).
    #[serde(default)]
    pub lateral_mirror_averaging: bool,
    /// z-score statistics of the network's input features (x, y, then the lane offset when read) and of
    /// its targets (x, y), metres.
    pub input_mean: Vec<f32>,
    pub input_std: Vec<f32>,
    pub target_mean: [f32; 2],
    pub target_std: [f32; 2],
}

impl GruConfig {
    /// Paper stack, paper data conventions, identity normalisation (set from data before training).
    pub fn paper() -> Self {
        Self {
            architecture: Architecture::Paper,
            hidden: 64,
            history_len: 30,
            future_len: 30,
            dt_s: 0.1,
            calibration: Calibration::SplittingPointX,
            residual_over_constant_velocity: false,
            input_displacements: false,
            lane_offset_input: false,
            lateral_mirror_averaging: false,
            input_mean: vec![0.0; 2],
            input_std: vec![1.0; 2],
            target_mean: [0.0; 2],
            target_std: [1.0; 2],
        }
    }

    /// Encoder-decoder with `hidden` units, calibrated on the last observed point.
    pub fn seq2seq(hidden: usize) -> Self {
        Self {
            architecture: Architecture::Seq2seq,
            hidden,
            calibration: Calibration::LastObservedXy,
            residual_over_constant_velocity: true,
            input_displacements: true,
            ..Self::paper()
        }
    }

    /// This config, also reading the lane offset ([`lane_offset_input`](Self::lane_offset_input)), with
    /// identity normalisation for the extra feature.
    pub fn with_lane_offset_input(mut self) -> Self {
        self.lane_offset_input = true;
        self.input_mean.resize(self.feature_count(), 0.0);
        self.input_std.resize(self.feature_count(), 1.0);
        self
    }

    pub fn validate(&self) -> Result<(), PredictorError> {
        let bad = |field: &str, reason: &str| Err(PredictorError::config(field, reason));
        if self.hidden == 0 || self.hidden > MAX_HIDDEN {
            return bad("hidden", &format!("must be in 1..={MAX_HIDDEN}"));
        }
        if self.history_len < 2 || self.future_len == 0 {
            return bad("history_len", "needs at least 2 history points and 1 future point");
        }
        if self.architecture == Architecture::Paper && self.history_len != self.future_len {
            return bad("future_len", "the paper stack emits one future point per history point");
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return bad("dt_s", "must be > 0");
        }
        if self.lateral_mirror_averaging && self.calibration != Calibration::LastObservedXy {
            return bad("lateral_mirror_averaging", "needs the last_observed_xy calibration");
        }
        if self.input_mean.len() != self.feature_count() || self.input_std.len() != self.feature_count() {
            return bad("input_mean", &format!("needs one statistic per input feature ({})", self.feature_count()));
        }
        let stats = self.input_mean.iter().chain(&self.input_std).chain(&self.target_mean).chain(&self.target_std);
        if stats.into_iter().any(|v| !v.is_finite()) || self.input_std.iter().chain(&self.target_std).any(|&s| s <= 0.0)
        {
            return bad("input_std", "normalisation statistics must be finite with positive deviations");
        }
        Ok(())
    }

    /// Names and shapes of every tensor of the network (PyTorch conventions: `weight_ih_l0` is
    /// `[3 H, I]` with gates r, z, n; `nn.Linear.weight` is `[out, in]`).
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let gru = |name: &str, input: usize, hidden: usize| {
            vec![
                (format!("{name}.weight_ih_l0"), vec![3 * hidden, input]),
                (format!("{name}.weight_hh_l0"), vec![3 * hidden, hidden]),
                (format!("{name}.bias_ih_l0"), vec![3 * hidden]),
                (format!("{name}.bias_hh_l0"), vec![3 * hidden]),
            ]
        };
        let linear = |name: &str, input: usize, output: usize| {
            vec![(format!("{name}.weight"), vec![output, input]), (format!("{name}.bias"), vec![output])]
        };
        let features = self.feature_count();
        match self.architecture {
            Architecture::Paper => [
                gru("gru1", features, 64),
                vec![("norm1.weight".into(), vec![64]), ("norm1.bias".into(), vec![64])],
                linear("fc1", 64, 64),
                gru("gru2", 64, 128),
                linear("fc2", 128, 2),
            ]
            .concat(),
            Architecture::Seq2seq => {
                let h = self.hidden;
                [gru("encoder", features, h), gru("decoder", h, h), linear("head", h, 2)].concat()
            }
        }
    }
}

/// Constant-velocity extrapolation of a flat `x, y` history's last step over `future_len` points.
pub fn constant_velocity_extension(history: &[f32], future_len: usize) -> Vec<f32> {
    let extension = ConstantVelocity::of(history);
    (1..=future_len).flat_map(|k| extension.point(k)).collect()
}

/// A flat `x, y` history's last point and last step, which constant velocity repeats.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConstantVelocity {
    last: [f32; 2],
    step: [f32; 2],
}

impl ConstantVelocity {
    pub(crate) fn of(history: &[f32]) -> Self {
        let m = history.len() / 2;
        let last = [history[2 * m - 2], history[2 * m - 1]];
        let prev = if m >= 2 { [history[2 * m - 4], history[2 * m - 3]] } else { last };
        Self { last, step: [last[0] - prev[0], last[1] - prev[1]] }
    }

    /// The `k`-th point after the last one (`k >= 1`).
    pub(crate) fn point(&self, k: usize) -> [f32; 2] {
        [self.last[0] + k as f32 * self.step[0], self.last[1] + k as f32 * self.step[1]]
    }
}

impl GruConfig {
    /// Input features per history step: `x`, `y` (or their displacements), and the lane offset when read.
    pub fn feature_count(&self) -> usize {
        if self.lane_offset_input {
            3
        } else {
            2
        }
    }

    /// The network's input sequence (flat, [`feature_count`](Self::feature_count) values per step, before
    /// normalisation) for a calibrated history (flat `x, y`) whose last point's lane centre lies at
    /// `lane_center_y` in the same calibrated frame (metres; read only with `lane_offset_input`).
    pub fn input_features(&self, history: &[f32], lane_center_y: f32) -> Vec<f32> {
        let mut out = Vec::with_capacity(history.len() / 2 * self.feature_count());
        self.extend_input_features(history, lane_center_y, &mut out);
        out
    }

    /// [`input_features`](Self::input_features) appended to `out`.
    pub(crate) fn extend_input_features(&self, history: &[f32], lane_center_y: f32, out: &mut Vec<f32>) {
        let steps = history.len() / 2;
        for t in 0..steps {
            let (x, y) = (history[2 * t], history[2 * t + 1]);
            if self.input_displacements && steps >= 2 {
                // The first step repeats the second's displacement (no point before it).
                let prev = t.max(1) - 1;
                let next = prev + 1;
                out.extend([history[2 * next] - history[2 * prev], history[2 * next + 1] - history[2 * prev + 1]]);
            } else {
                out.extend([x, y]);
            }
            if self.lane_offset_input {
                out.push(y - lane_center_y);
            }
        }
    }

    /// Training targets for one sample: the future itself, or its deviation from constant velocity.
    pub fn targets(&self, history: &[f32], future: &[f32]) -> Vec<f32> {
        if self.residual_over_constant_velocity {
            let cv = constant_velocity_extension(history, self.future_len);
            future.iter().zip(cv).map(|(f, c)| f - c).collect()
        } else {
            future.to_vec()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displacement_features_and_residual_targets() {
        let config = GruConfig::seq2seq(8);
        let history = [-3.0, 0.0, -2.0, 0.5, -1.0, 0.5, 0.0, 0.0];
        assert_eq!(config.input_features(&history, 0.0), vec![1.0, 0.5, 1.0, 0.5, 1.0, 0.0, 1.0, -0.5]);
        assert_eq!(GruConfig::paper().input_features(&history, 0.0), history.to_vec());
        // The lane offset follows each step's (calibrated) y: here the lane centre is 0.25 m above the last point.
        let lanes = config.clone().with_lane_offset_input();
        assert!(lanes.validate().is_ok());
        assert_eq!(
            lanes.input_features(&history, 0.25),
            vec![1.0, 0.5, -0.25, 1.0, 0.5, 0.25, 1.0, 0.0, 0.25, 1.0, -0.5, -0.25]
        );
        // Constant velocity of the last step (1, -0.5) continued; the targets are the deviations from it.
        assert_eq!(constant_velocity_extension(&history, 2), vec![1.0, -0.5, 2.0, -1.0]);
        assert_eq!(config.targets(&history, &[1.0, -0.5, 2.5, -1.0]), vec![0.0, 0.0, 0.5, 0.0]);
    }
}
