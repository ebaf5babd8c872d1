//! The GRU as a `TrajectoryPredictor`: calibration, batched pure-Rust inference and the shipped model.

use std::cell::RefCell;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use rayon::prelude::*;

use super::config::{ConstantVelocity, GruConfig};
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
        // The fields are public: a config built in code is checked here as a parsed one is.
        weights.config.validate()?;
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

    /// Network output for calibrated histories (each at least `history_len` points, metres; the first
    /// `history_len` are read) as calibrated futures; `lane_centers_y[b]` is the centre of the lane
    /// history `b`'s last point is in, in its calibrated frame (read by road-aware models only; may be
    /// empty otherwise). With [`GruConfig::lateral_mirror_averaging`] each prediction is averaged with the
    /// mirror image of its mirrored history's (one batch of twice the size). Errors name a short history
    /// or, for a road-aware model, a missing lane centre.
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
        over_pool(histories.len(), |part| {
            with_prediction_scratch(|s| {
                s.clear();
                for h in &histories[part.clone()] {
                    s.histories.extend_from_slice(&h[..m]);
                }
                if self.config.lane_offset_input {
                    s.centers.extend_from_slice(&lane_centers_y[part.clone()]);
                }
                let points = self.calibrated_futures(s, part.len());
                Ok(split_rows(&s.futures, part.len(), points))
            })
        })
    }

    /// The calibrated futures (`points` per history, returned; at least one, as the config's lengths are
    /// validated) of the `n` histories and lane centres in `s`, into `s.futures`: features,
    /// normalisation, the network two samples at a time (with mirror averaging, a history and its mirror
    /// image), the outputs' denormalisation and the average.
    fn calibrated_futures(&self, s: &mut PredictionScratch, n: usize) -> usize {
        let c = &self.config;
        let (m, nf) = (c.history_len, c.feature_count());
        let mirrored = c.lateral_mirror_averaging;
        if mirrored {
            // Reflection about the lane centre is, in the frame calibrated on the last point, `y -> -y`
            // for the points and the lane centre alike.
            s.histories.extend_from_within(..n * m);
            s.histories[n * m..].iter_mut().for_each(|p| p[1] = -p[1]);
            let centers = s.centers.len();
            s.centers.extend_from_within(..);
            s.centers[centers..].iter_mut().for_each(|y| *y = -*y);
        }
        let samples = if mirrored { 2 * n } else { n };
        let history = |b: usize| s.histories[b * m..(b + 1) * m].as_flattened();
        s.inputs.clear();
        for b in 0..samples {
            let start = s.inputs.len();
            c.extend_input_features(history(b), s.centers.get(b).copied().unwrap_or(0.0), &mut s.inputs);
            for (i, f) in s.inputs[start..].iter_mut().enumerate() {
                *f = (*f - c.input_mean[i % nf]) / c.input_std[i % nf];
            }
        }
        let steps = self.network.output_steps(m, c.future_len);
        let (input_len, output_len) = (m * nf, 2 * steps);
        s.outputs.clear();
        s.outputs.resize(samples * output_len, 0.0);
        let mut inputs = s.inputs.chunks_exact(2 * input_len);
        let mut outputs = s.outputs.chunks_exact_mut(2 * output_len);
        for (input, output) in (&mut inputs).zip(&mut outputs) {
            let (first, second) = input.split_at(input_len);
            let (first_out, second_out) = output.split_at_mut(output_len);
            self.network.forward_pair(self.kernels, [first, second], [first_out, second_out]);
        }
        if !inputs.remainder().is_empty() {
            self.network.forward_sample(self.kernels, inputs.remainder(), outputs.into_remainder());
        }
        let points = steps.min(c.future_len);
        let outputs = &s.outputs;
        let future = |b: usize| {
            let base = c.residual_over_constant_velocity.then(|| ConstantVelocity::of(history(b)));
            (0..points).map(move |k| {
                let o = &outputs[b * output_len + 2 * k..];
                let base = base.map_or([0.0; 2], |cv| cv.point(k + 1));
                [
                    o[0] * c.target_std[0] + c.target_mean[0] + base[0],
                    o[1] * c.target_std[1] + c.target_mean[1] + base[1],
                ]
            })
        };
        s.futures.clear();
        for b in 0..n {
            if mirrored {
                let averaged = future(b).zip(future(n + b)).map(|(p, q)| [0.5 * (p[0] + q[0]), 0.5 * (p[1] - q[1])]);
                s.futures.extend(averaged);
            } else {
                s.futures.extend(future(b));
            }
        }
        points
    }

    /// The error of a road this model cannot predict on: an invalid one, or none for a road-aware model.
    fn check_lanes(&self, lanes: Option<&LaneLayout>) -> Result<(), PredictorError> {
        match lanes {
            Some(lanes) => lanes.validate(),
            None if self.config.lane_offset_input => {
                Err(PredictorError::invalid("lanes", "this model reads the lane layout; the request has none"))
            }
            None => Ok(()),
        }
    }

    /// The errors of absolute histories (named by their place in `histories`) and of the road that
    /// [`Self::absolute_futures`] would meet, checked before a batch is split.
    fn check_absolute_histories(
        &self,
        histories: &[&[[f64; 2]]],
        lanes: Option<&LaneLayout>,
    ) -> Result<(), PredictorError> {
        self.check_lanes(lanes)?;
        let m = self.config.history_len;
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
        }
        Ok(())
    }

    /// The absolute futures (`points` per history, returned) of absolute histories checked by
    /// [`Self::check_absolute_histories`], into `s.absolute`: calibration, the network, and the paper's
    /// offset alignment; with the road, every point kept on it.
    fn absolute_futures(
        &self,
        histories: &[&[[f64; 2]]],
        lanes: Option<&LaneLayout>,
        s: &mut PredictionScratch,
    ) -> usize {
        let c = &self.config;
        let m = c.history_len;
        s.clear();
        for h in histories {
            let h = &h[h.len() - m..];
            let origin = c.calibration.origin(h, None);
            s.histories.extend(h.iter().map(|p| [(p[0] - origin[0]) as f32, (p[1] - origin[1]) as f32]));
            if let (Some(lanes), true) = (lanes, c.lane_offset_input) {
                s.centers.push((lanes.center_of_lane_at(h[m - 1][1]) - origin[1]) as f32);
            }
            s.origins.push((origin, h[m - 1]));
        }
        let points = self.calibrated_futures(s, histories.len());
        let PredictionScratch { futures, origins, absolute, .. } = s;
        for (future, &(origin, current)) in futures.chunks_exact(points).zip(origins.iter()) {
            let start = absolute.len();
            absolute.extend(future.iter().map(|p| [p[0] as f64 + origin[0], p[1] as f64 + origin[1]]));
            let abs = &mut absolute[start..];
            if c.calibration == Calibration::SplittingPointX && abs.len() >= 2 {
                // Paper Sec. IV-B: shift the prediction so that its start lines up with the TV's current
                // position (the point one step before the first predicted one).
                let start = [2.0 * abs[0][0] - abs[1][0], 2.0 * abs[0][1] - abs[1][1]];
                let offset = [current[0] - start[0], current[1] - start[1]];
                for p in abs.iter_mut() {
                    p[0] += offset[0];
                    p[1] += offset[1];
                }
            }
            if let Some(lanes) = lanes {
                for p in abs.iter_mut() {
                    p[1] = lanes.clamp_to_road(p[1]);
                }
            }
        }
        points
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
        self.check_absolute_histories(histories, lanes)?;
        over_pool(histories.len(), |part| {
            with_prediction_scratch(|s| {
                let points = self.absolute_futures(&histories[part.clone()], lanes, s);
                Ok(split_rows(&s.absolute, part.len(), points))
            })
        })
    }

    /// The errors [`TrajectoryPredictor::predict`] gives for `request` before running the network.
    fn check_request(&self, request: &PredictionRequest<'_>) -> Result<(), PredictorError> {
        request.validate()?;
        self.check_lanes(request.lanes.as_ref())?;
        self.check_histories(request.history.len(), request.history_dt_s)
    }

    /// Whether histories of `len` points `dt_s` seconds apart are what this model reads: at least its
    /// `history_len` points, at the spacing it was trained on. The one rule, checked by every request and
    /// by a simulation's config that gives the model its histories (so that a mismatch is refused where
    /// it is configured, not at the first prediction).
    pub fn check_histories(&self, len: usize, dt_s: f64) -> Result<(), PredictorError> {
        if (dt_s - self.config.dt_s).abs() > 1e-9 {
            return Err(PredictorError::invalid(
                "history_dt_s",
                format!("the model was trained on points {} s apart, got {dt_s}", self.config.dt_s),
            ));
        }
        if len < self.config.history_len {
            return Err(PredictorError::invalid(
                "history_len",
                format!("the model reads {} points, got {len}", self.config.history_len),
            ));
        }
        Ok(())
    }
}

/// Buffers of one thread's predictions, sized by its first call and reused by every later one: a
/// prediction allocates nothing but what it returns.
#[derive(Default)]
struct PredictionScratch {
    /// Calibrated histories, `history_len` points each, back to back; with mirror averaging followed by
    /// their mirror images.
    histories: Vec<[f32; 2]>,
    /// Each calibrated history's lane centre (road-aware models only).
    centers: Vec<f32>,
    /// Each absolute history's calibration origin and last point.
    origins: Vec<([f64; 2], [f64; 2])>,
    /// Normalised network inputs, one sample after another.
    inputs: Vec<f32>,
    /// Network outputs, one sample after another.
    outputs: Vec<f32>,
    /// Calibrated (mirror-averaged) futures, one history's after another.
    futures: Vec<[f32; 2]>,
    /// Absolute futures, one history's after another.
    absolute: Vec<[f64; 2]>,
}

impl PredictionScratch {
    /// Empties every buffer (keeping its capacity).
    fn clear(&mut self) {
        self.histories.clear();
        self.centers.clear();
        self.origins.clear();
        self.absolute.clear();
    }
}

thread_local! {
    static PREDICTION_SCRATCH: RefCell<PredictionScratch> = RefCell::new(PredictionScratch::default());
}

fn with_prediction_scratch<R>(work: impl FnOnce(&mut PredictionScratch) -> R) -> R {
    PREDICTION_SCRATCH.with(|s| work(&mut s.borrow_mut()))
}

/// `rows` vectors of `len` values each from the flat `values`.
fn split_rows<T: Copy>(values: &[T], rows: usize, len: usize) -> Vec<Vec<T>> {
    (0..rows).map(|r| values[r * len..(r + 1) * len].to_vec()).collect()
}

/// Positions at `step_dt_s, 2 step_dt_s, ..` (`steps` of them) by linear interpolation of `future`
/// (points `dt_s` apart, the first `dt_s` after `current`); beyond the last point it extrapolates linearly.
pub fn resample(current: [f64; 2], future: &[[f64; 2]], dt_s: f64, steps: usize, step_dt_s: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(steps);
    resample_into(current, future, dt_s, steps, step_dt_s, &mut out);
    out
}

/// [`resample`] into `out` (replacing its contents).
fn resample_into(
    current: [f64; 2],
    future: &[[f64; 2]],
    dt_s: f64,
    steps: usize,
    step_dt_s: f64,
    out: &mut Vec<[f64; 2]>,
) {
    let point = |i: usize| if i == 0 { current } else { future[i - 1] };
    let n = future.len();
    out.clear();
    out.extend((1..=steps).map(|k| {
        let u = k as f64 * step_dt_s / dt_s;
        let i = (u.floor() as usize).min(n.saturating_sub(1));
        let frac = u - i as f64;
        let (a, b) = (point(i), point(i + 1));
        [a[0] + frac * (b[0] - a[0]), a[1] + frac * (b[1] - a[1])]
    }));
}

impl GruPredictor {
    /// [`TrajectoryPredictor::predict`] of each request, the network run once per group of requests on
    /// the same road (mirror averaging and lane input included), each resampled to its own steps.
    pub fn predict_requests(&self, requests: &[PredictionRequest<'_>]) -> Result<Vec<Vec<[f64; 2]>>, PredictorError> {
        requests.iter().try_for_each(|r| self.check_request(r))?;
        over_pool(requests.len(), |part| self.predict_checked_requests(&requests[part]))
    }

    /// [`Self::predict_requests`] on the calling thread only, for a caller that must not wait for other
    /// threads (one on a pool's worker, under locks that the pool's other jobs may take).
    pub fn predict_requests_on_this_thread(
        &self,
        requests: &[PredictionRequest<'_>],
    ) -> Result<Vec<Vec<[f64; 2]>>, PredictorError> {
        requests.iter().try_for_each(|r| self.check_request(r))?;
        self.predict_checked_requests(requests)
    }

    /// [`Self::predict_requests`] of requests that passed [`Self::check_request`], on this thread.
    fn predict_checked_requests(
        &self,
        requests: &[PredictionRequest<'_>],
    ) -> Result<Vec<Vec<[f64; 2]>>, PredictorError> {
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
            with_prediction_scratch(|s| -> Result<(), PredictorError> {
                let points = self.absolute_futures(&histories, lanes.as_ref(), s);
                for (&i, future) in group.iter().zip(s.absolute.chunks_exact(points)) {
                    let r = &requests[i];
                    resample_into(r.current_position()?, future, self.config.dt_s, r.steps, r.step_dt_s, &mut out[i]);
                    done[i] = true;
                }
                Ok(())
            })?;
        }
        Ok(out)
    }
}

/// The fewest predictions that a call splits over the rayon pool it runs in (the global pool, one
/// thread per core, unless the caller installed another). A prediction costs several times what
/// handing work to a waiting thread does, so a few are already worth splitting.
pub const POOL_SPLIT_MIN_PREDICTIONS: usize = 4;

/// `predict` of the batch `0..n`, split into one contiguous part per thread of the current rayon pool
/// when the batch is large enough, the parts' results concatenated in order. Splitting leaves every
/// prediction's bits as they are: no sample's arithmetic reads another's
/// (`kernels::tests::a_batch_predicts_what_each_history_predicts_alone`), so the answer does not depend
/// on the number of threads.
fn over_pool<R: Send>(
    n: usize,
    predict: impl Fn(Range<usize>) -> Result<Vec<R>, PredictorError> + Sync,
) -> Result<Vec<R>, PredictorError> {
    // The batch size first: asking for the pool's size starts the global pool, whose threads a single
    // prediction has no use for.
    if n < POOL_SPLIT_MIN_PREDICTIONS || rayon::current_num_threads() < 2 {
        return predict(0..n);
    }
    let threads = rayon::current_num_threads();
    let part = n.div_ceil(threads);
    let parts: Vec<_> =
        (0..n.div_ceil(part)).into_par_iter().map(|k| predict(k * part..n.min((k + 1) * part))).collect();
    let mut out = Vec::with_capacity(n);
    for answers in parts {
        out.extend(answers?);
    }
    Ok(out)
}

impl TrajectoryPredictor for GruPredictor {
    fn name(&self) -> &str {
        "gru"
    }

    fn predict(&mut self, request: &PredictionRequest<'_>) -> Result<Vec<[f64; 2]>, PredictorError> {
        let mut out = Vec::with_capacity(request.steps);
        self.predict_into(request, &mut out)?;
        Ok(out)
    }

    fn predict_into(&mut self, request: &PredictionRequest<'_>, out: &mut Vec<[f64; 2]>) -> Result<(), PredictorError> {
        self.check_request(request)?;
        with_prediction_scratch(|s| {
            let points = self.absolute_futures(std::slice::from_ref(&request.history), request.lanes.as_ref(), s);
            let current = request.current_position()?;
            resample_into(current, &s.absolute[..points], self.config.dt_s, request.steps, request.step_dt_s, out);
            Ok(())
        })
    }

    fn clone_box(&self) -> Box<dyn TrajectoryPredictor> {
        Box::new(self.clone())
    }
}
