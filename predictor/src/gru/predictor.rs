//! The GRU as a `TrajectoryPredictor`: calibration, batched pure-Rust inference and the shipped model.

use std::path::Path;
use std::sync::Arc;

use super::config::{constant_velocity_extension, GruConfig};
use super::kernels::KernelPath;
use super::network::{Network, TensorMap};
use super::weights::GruWeights;
use crate::dataset::Calibration;
use crate::error::PredictorError;
use crate::lanes::LaneLayout;
use crate::traits::{PredictionRequest, TrajectoryPredictor};

/// The GRU predictor, pure Rust (no libtorch) from a weight file.
#[derive(Debug, Clone)]
pub struct GruPredictor {
    config: GruConfig,
    /// Shared by clones (the weights are immutable), so cloning a driver is cheap.
    network: Arc<Network>,
    kernels: KernelPath,
}

/// The shipped default model (seq2seq trained on the augmented data set; see the README for the command
/// that reproduces it), embedded so that nothing needs a file at run time.
const SHIPPED_MODEL: &[u8] = include_bytes!("../../models/gru_default.safetensors");

impl GruPredictor {
    /// The shipped default model, parsed once per process.
    pub fn shipped() -> Self {
        static SHIPPED: std::sync::OnceLock<GruPredictor> = std::sync::OnceLock::new();
        SHIPPED
            .get_or_init(|| {
                Self::from_weights(&Self::shipped_weights()).expect("the shipped model's tensors match its config")
            })
            .clone()
    }

    /// The shipped model's weights and metadata (its training data's record among them).
    pub fn shipped_weights() -> GruWeights {
        GruWeights::from_bytes(SHIPPED_MODEL).expect("the shipped model file is valid (checked by the predictor tests)")
    }

    pub fn from_weights(weights: &GruWeights) -> Result<Self, PredictorError> {
        let tensors = TensorMap::new(&weights.config, weights.tensors.clone())?;
        Ok(Self {
            config: weights.config.clone(),
            network: Arc::new(Network::from_tensors(&weights.config, &tensors)),
            kernels: KernelPath::detect(),
        })
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PredictorError> {
        Self::from_weights(&GruWeights::from_bytes(bytes)?)
    }

    pub fn load(path: &Path) -> Result<Self, PredictorError> {
        Self::from_weights(&GruWeights::load(path)?)
    }

    pub fn config(&self) -> &GruConfig {
        &self.config
    }

    #[cfg(test)]
    pub(crate) fn network(&self) -> &Network {
        &self.network
    }

    /// Network output for calibrated histories (each `history_len` points, metres) as calibrated futures;
    /// `lane_centers_y[b]` is the centre of the lane history `b`'s last point is in, in its calibrated
    /// frame (read by road-aware models only; may be empty otherwise). With
    /// [`GruConfig::lateral_mirror_averaging`] each prediction is averaged with the mirror image of its
    /// mirrored history's (one batch of twice the size). Errors name a short history or, for a road-aware
    /// model, a missing lane centre.
    pub fn forward_calibrated(
        &self,
        histories: &[&[[f32; 2]]],
        lane_centers_y: &[f32],
    ) -> Result<Vec<Vec<[f32; 2]>>, PredictorError> {
        let m = self.config.history_len;
        if let Some(i) = histories.iter().position(|h| h.len() < m) {
            return Err(PredictorError::invalid(
                "history",
                format!("sample {i}: needs {m} points, got {}", histories[i].len()),
            ));
        }
        if self.config.lane_offset_input && lane_centers_y.len() != histories.len() {
            return Err(PredictorError::invalid(
                "lane_centers_y",
                format!(
                    "this model reads the lane centre of every history: {} for {} histories",
                    lane_centers_y.len(),
                    histories.len()
                ),
            ));
        }
        if !self.config.lateral_mirror_averaging {
            return Ok(self.network_futures(histories, lane_centers_y));
        }
        // Reflection about the lane centre is, in the frame calibrated on the last point, `y -> -y`
        // for the points and the lane centre alike.
        let mirror = |p: &[f32; 2]| [p[0], -p[1]];
        let mirrored: Vec<Vec<[f32; 2]>> = histories.iter().map(|h| h.iter().map(mirror).collect()).collect();
        let mut both: Vec<&[[f32; 2]]> = histories.to_vec();
        both.extend(mirrored.iter().map(|h| h.as_slice()));
        let mut centers = lane_centers_y.to_vec();
        centers.extend(lane_centers_y.iter().map(|c| -c));
        let futures = self.network_futures(&both, &centers);
        let (direct, reflected) = futures.split_at(histories.len());
        Ok(direct
            .iter()
            .zip(reflected)
            .map(|(d, r)| d.iter().zip(r).map(|(p, q)| [0.5 * (p[0] + q[0]), 0.5 * (p[1] - q[1])]).collect())
            .collect())
    }

    /// The network's futures for histories already checked by [`forward_calibrated`](Self::forward_calibrated),
    /// one sample at a time through the fused kernels.
    fn network_futures(&self, histories: &[&[[f32; 2]]], lane_centers_y: &[f32]) -> Vec<Vec<[f32; 2]>> {
        let c = &self.config;
        let (m, nf) = (c.history_len, c.feature_count());
        let steps = self.network.output_steps(m, c.future_len);
        let flat: Vec<Vec<f32>> = histories.iter().map(|h| h[..m].iter().flatten().copied().collect()).collect();
        let inputs: Vec<Vec<f32>> = flat
            .iter()
            .enumerate()
            .map(|(b, h)| {
                let mut features = c.input_features(h, lane_centers_y.get(b).copied().unwrap_or(0.0));
                for (i, f) in features.iter_mut().enumerate() {
                    *f = (*f - c.input_mean[i % nf]) / c.input_std[i % nf];
                }
                features
            })
            .collect();
        let mut outputs = vec![vec![0.0_f32; 2 * steps]; inputs.len()];
        // Two samples at a time (with mirror averaging, a history and its mirror image), an odd last alone.
        for (pair, out) in inputs.chunks_exact(2).zip(outputs.chunks_exact_mut(2)) {
            let (first, second) = out.split_at_mut(1);
            self.network.forward_pair(self.kernels, [&pair[0], &pair[1]], [&mut first[0], &mut second[0]]);
        }
        if let (Some(input), Some(out)) =
            (inputs.chunks_exact(2).remainder().first(), outputs.chunks_exact_mut(2).into_remainder().first_mut())
        {
            self.network.forward_sample(self.kernels, input, out);
        }
        flat.iter()
            .zip(&outputs)
            .map(|(h, out)| {
                let base = if c.residual_over_constant_velocity {
                    constant_velocity_extension(h, c.future_len)
                } else {
                    vec![0.0; 2 * c.future_len]
                };
                out.chunks_exact(2)
                    .zip(base.chunks_exact(2))
                    .map(|(o, base)| {
                        [
                            o[0] * c.target_std[0] + c.target_mean[0] + base[0],
                            o[1] * c.target_std[1] + c.target_mean[1] + base[1],
                        ]
                    })
                    .collect()
            })
            .collect()
    }

    /// This predictor on the kernels of `path` (the run-time choice is the widest the CPU has), for
    /// comparing the paths; `None` when this CPU cannot run them.
    pub fn with_kernel_path(mut self, path: KernelPath) -> Option<Self> {
        KernelPath::available().contains(&path).then(|| {
            self.kernels = path;
            self
        })
    }

    /// The kernels this predictor's inference runs on.
    pub fn kernel_path(&self) -> KernelPath {
        self.kernels
    }

    /// Absolute future positions (`future_len` points, `dt_s` apart, the first `dt_s` after the last
    /// history point) for absolute histories of at least `history_len` points; uses their last points.
    /// Calibration and the paper's offset alignment are applied here. With the road (`lanes`) every
    /// predicted point is kept on it; a road-aware model needs it.
    pub fn predict_batch(
        &self,
        histories: &[&[[f64; 2]]],
        lanes: Option<&LaneLayout>,
    ) -> Result<Vec<Vec<[f64; 2]>>, PredictorError> {
        let m = self.config.history_len;
        match lanes {
            Some(lanes) => lanes.validate()?,
            None if self.config.lane_offset_input => {
                return Err(PredictorError::invalid("lanes", "this model reads the lane layout; the request has none"))
            }
            None => {}
        }
        let mut origins = Vec::with_capacity(histories.len());
        let mut calibrated: Vec<Vec<[f32; 2]>> = Vec::with_capacity(histories.len());
        let mut lane_centers_y = Vec::with_capacity(histories.len());
        for (i, h) in histories.iter().enumerate() {
            if h.len() < m {
                return Err(PredictorError::invalid(
                    "history",
                    format!("sample {i}: needs {m} points, got {}", h.len()),
                ));
            }
            if h.iter().flatten().any(|v| !v.is_finite()) {
                return Err(PredictorError::invalid("history", format!("sample {i}: must be finite")));
            }
            let h = &h[h.len() - m..];
            let origin = self.config.calibration.origin(h, None);
            calibrated.push(h.iter().map(|p| [(p[0] - origin[0]) as f32, (p[1] - origin[1]) as f32]).collect());
            if let Some(lanes) = lanes {
                lane_centers_y.push((lanes.center_of_lane_at(h[m - 1][1]) - origin[1]) as f32);
            }
            origins.push((origin, h[m - 1]));
        }
        let refs: Vec<&[[f32; 2]]> = calibrated.iter().map(|v| v.as_slice()).collect();
        let futures = self.forward_calibrated(&refs, &lane_centers_y)?;
        Ok(futures
            .into_iter()
            .zip(origins)
            .map(|(f, (origin, current))| {
                let mut abs: Vec<[f64; 2]> =
                    f.iter().map(|p| [p[0] as f64 + origin[0], p[1] as f64 + origin[1]]).collect();
                if self.config.calibration == Calibration::SplittingPointX && abs.len() >= 2 {
                    // Paper Sec. IV-B: shift the prediction so that its start lines up with the TV's
                    // current position (the point one step before the first predicted one).
                    let start = [2.0 * abs[0][0] - abs[1][0], 2.0 * abs[0][1] - abs[1][1]];
                    let offset = [current[0] - start[0], current[1] - start[1]];
                    for p in &mut abs {
                        p[0] += offset[0];
                        p[1] += offset[1];
                    }
                }
                if let Some(lanes) = lanes {
                    for p in &mut abs {
                        p[1] = lanes.clamp_to_road(p[1]);
                    }
                }
                abs
            })
            .collect())
    }
}

/// Positions at `step_dt_s, 2 step_dt_s, ..` (`steps` of them) by linear interpolation of `future`
/// (points `dt_s` apart, the first `dt_s` after `current`); beyond the last point it extrapolates linearly.
pub fn resample(current: [f64; 2], future: &[[f64; 2]], dt_s: f64, steps: usize, step_dt_s: f64) -> Vec<[f64; 2]> {
    let point = |i: usize| if i == 0 { current } else { future[i - 1] };
    let n = future.len();
    (1..=steps)
        .map(|k| {
            let u = k as f64 * step_dt_s / dt_s;
            let i = (u.floor() as usize).min(n.saturating_sub(1));
            let frac = u - i as f64;
            let (a, b) = (point(i), point(i + 1));
            [a[0] + frac * (b[0] - a[0]), a[1] + frac * (b[1] - a[1])]
        })
        .collect()
}

impl GruPredictor {
    /// [`TrajectoryPredictor::predict`] of each request, the network run once per group of requests on
    /// the same road (mirror averaging and lane input included), each resampled to its own steps.
    pub fn predict_requests(&self, requests: &[PredictionRequest<'_>]) -> Result<Vec<Vec<[f64; 2]>>, PredictorError> {
        for request in requests {
            request.validate()?;
            if (request.history_dt_s - self.config.dt_s).abs() > 1e-9 {
                return Err(PredictorError::invalid(
                    "history_dt_s",
                    format!(
                        "the model was trained on points {} s apart, got {}",
                        self.config.dt_s, request.history_dt_s
                    ),
                ));
            }
        }
        let mut out = vec![Vec::new(); requests.len()];
        let mut done = vec![false; requests.len()];
        for first in 0..requests.len() {
            if done[first] {
                continue;
            }
            let lanes = requests[first].lanes;
            let group: Vec<usize> =
                (first..requests.len()).filter(|&i| !done[i] && requests[i].lanes == lanes).collect();
            let histories: Vec<&[[f64; 2]]> = group.iter().map(|&i| requests[i].history).collect();
            let futures = self.predict_batch(&histories, lanes.as_ref())?;
            for (&i, future) in group.iter().zip(futures) {
                let r = &requests[i];
                out[i] = resample(r.current_position()?, &future, self.config.dt_s, r.steps, r.step_dt_s);
                done[i] = true;
            }
        }
        Ok(out)
    }
}

impl TrajectoryPredictor for GruPredictor {
    fn name(&self) -> &str {
        "gru"
    }

    fn predict(&mut self, request: &PredictionRequest<'_>) -> Result<Vec<[f64; 2]>, PredictorError> {
        self.predict_requests(std::slice::from_ref(request)).map(|mut p| p.remove(0))
    }

    fn clone_box(&self) -> Box<dyn TrajectoryPredictor> {
        Box::new(self.clone())
    }
}
