//! Training the GRU networks with tch (libtorch autograd, Adam). Compiled with the `train` feature only;
//! the trained weights are exported to [`GruWeights`] and inferred in pure Rust everywhere else.

use std::collections::HashMap;
use std::time::Instant;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, OptimizerConfig, RNN};
use tch::{Device, Kind, Tensor};

use crate::dataset::Dataset;
use crate::error::PredictorError;
use crate::gru::{Architecture, GruConfig, GruWeights};

/// Optimiser settings. Defaults are the paper's: Adam, learning rate 0.01, 30 epochs, mini-batch 132
/// (3973 samples -> 31 iterations per epoch, 930 in all; the paper reports about 900).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// Multiply the learning rate by this after every epoch (1 = constant, the paper's setting).
    pub lr_decay_per_epoch: f64,
    /// Global gradient-norm clip (0 = off).
    pub grad_clip: f64,
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self { epochs: 30, batch_size: 132, learning_rate: 0.01, lr_decay_per_epoch: 1.0, grad_clip: 1.0, seed: 0 }
    }
}

impl TrainConfig {
    /// Checks every setting before a run: a learning rate or decay that is not a positive finite number
    /// turns every weight into NaN within an iteration or an epoch, a run that reports nothing wrong.
    pub fn validate(&self) -> Result<(), PredictorError> {
        if self.epochs == 0 || self.batch_size == 0 {
            return Err(PredictorError::config(
                if self.epochs == 0 { "epochs" } else { "batch_size" },
                "must be at least 1",
            ));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(PredictorError::config(
                "learning_rate",
                format!("must be a finite number > 0, got {}", self.learning_rate),
            ));
        }
        if !(self.lr_decay_per_epoch > 0.0 && self.lr_decay_per_epoch <= 1.0) {
            return Err(PredictorError::config(
                "lr_decay_per_epoch",
                format!("must be in (0, 1] (a factor per epoch), got {}", self.lr_decay_per_epoch),
            ));
        }
        if !(self.grad_clip.is_finite() && self.grad_clip >= 0.0) {
            return Err(PredictorError::config(
                "grad_clip",
                format!("must be a finite number >= 0 (0 = off), got {}", self.grad_clip),
            ));
        }
        Ok(())
    }
}

/// What a training run produced.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    pub weights: GruWeights,
    /// Training RMSE (metres, element-wise) of each iteration's mini-batch.
    pub train_rmse: Vec<f64>,
    pub wall_time_s: f64,
}

enum Layers {
    Paper { gru1: nn::GRU, norm1: nn::LayerNorm, fc1: nn::Linear, gru2: nn::GRU, fc2: nn::Linear },
    Seq2seq { encoder: nn::GRU, decoder: nn::GRU, head: nn::Linear },
}

/// A network in tch with the same tensor names and maths as the pure-Rust one.
pub struct TchNetwork {
    vs: nn::VarStore,
    layers: Layers,
    config: GruConfig,
}

impl TchNetwork {
    /// Freshly initialised network (seeded).
    pub fn new(config: GruConfig, seed: u64) -> Self {
        tch::manual_seed(seed as i64);
        let vs = nn::VarStore::new(Device::Cpu);
        let root = vs.root();
        let rnn = nn::RNNConfig::default();
        let layers = match config.architecture {
            Architecture::Paper => Layers::Paper {
                gru1: nn::gru(&root / "gru1", config.feature_count() as i64, 64, rnn),
                norm1: nn::layer_norm(&root / "norm1", vec![64], Default::default()),
                fc1: nn::linear(&root / "fc1", 64, 64, Default::default()),
                gru2: nn::gru(&root / "gru2", 64, 128, rnn),
                fc2: nn::linear(&root / "fc2", 128, 2, Default::default()),
            },
            Architecture::Seq2seq => {
                let h = config.hidden as i64;
                Layers::Seq2seq {
                    encoder: nn::gru(&root / "encoder", config.feature_count() as i64, h, rnn),
                    decoder: nn::gru(&root / "decoder", h, h, rnn),
                    head: nn::linear(&root / "head", h, 2, Default::default()),
                }
            }
        };
        Self { vs, layers, config }
    }

    /// Normalised histories `[B, history, 2]` to normalised futures `[B, future, 2]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        match &self.layers {
            Layers::Paper { gru1, norm1, fc1, gru2, fc2 } => {
                let (h1, _) = gru1.seq(x);
                let f = fc1.forward(&norm1.forward(&h1)).relu();
                let (h2, _) = gru2.seq(&f);
                fc2.forward(&h2)
            }
            Layers::Seq2seq { encoder, decoder, head } => {
                let (_, state) = encoder.seq(x);
                let h = state.value(); // [1, B, H]
                let batch = x.size()[0];
                let context = h
                    .squeeze_dim(0)
                    .unsqueeze(1)
                    .expand([batch, self.config.future_len as i64, self.config.hidden as i64], false);
                let (out, _) = decoder.seq_init(&context.contiguous(), &state);
                head.forward(&out)
            }
        }
    }

    /// Current parameters as named row-major f32 tensors.
    pub fn export(&self) -> GruWeights {
        let tensors: HashMap<String, (Vec<usize>, Vec<f32>)> = self
            .vs
            .variables()
            .into_iter()
            .map(|(name, t)| {
                let shape = t.size().iter().map(|&d| d as usize).collect();
                let data = Vec::<f32>::try_from(t.detach().to_kind(Kind::Float).flatten(0, -1)).expect("f32 tensor");
                (name, (shape, data))
            })
            .collect();
        GruWeights { config: self.config.clone(), tensors, training_data: None }
    }
}

/// Per-feature mean and standard deviation of interleaved values (`dims` per step).
fn feature_stats(values: &[f32], dims: usize) -> (Vec<f32>, Vec<f32>) {
    let mut mean = vec![0.0f64; dims];
    let mut sq = vec![0.0f64; dims];
    let n = (values.len() / dims).max(1) as f64;
    for c in values.chunks_exact(dims) {
        for d in 0..dims {
            mean[d] += c[d] as f64;
            sq[d] += (c[d] as f64).powi(2);
        }
    }
    let mean: Vec<f64> = mean.iter().map(|m| m / n).collect();
    let std = (0..dims).map(|d| ((sq[d] / n - mean[d] * mean[d]).max(0.0).sqrt()).max(1e-3) as f32).collect();
    (mean.iter().map(|&m| m as f32).collect(), std)
}

/// The network's regression targets for every sample of `data`, flat like `data.futures`.
fn training_targets(config: &GruConfig, data: &Dataset) -> Vec<f32> {
    (0..data.len()).flat_map(|i| config.targets(data.history(i), data.future(i))).collect()
}

/// Samples `indices` of `values` (`len` steps of `mean.len()` features each), z-scored, as `[B, len, features]`.
fn normalised(values: &[f32], mean: &[f32], std: &[f32], len: usize, indices: &[usize]) -> Tensor {
    let dims = mean.len();
    let per = dims * len;
    let mut buf = Vec::with_capacity(indices.len() * per);
    for &i in indices {
        for (j, v) in values[i * per..(i + 1) * per].iter().enumerate() {
            buf.push((v - mean[j % dims]) / std[j % dims]);
        }
    }
    Tensor::from_slice(&buf).view([indices.len() as i64, len as i64, dims as i64])
}

/// Trains `config`'s network on `data` (normalisation fitted first); `on_iteration(i, total, rmse)`
/// reports progress. A run whose weights end non-finite (diverged) is an error, not a model.
pub fn train(
    mut config: GruConfig,
    data: &Dataset,
    tc: &TrainConfig,
    mut on_iteration: impl FnMut(usize, usize, f64),
) -> Result<TrainOutcome, PredictorError> {
    tc.validate()?;
    config.validate()?;
    if data.is_empty() {
        return Err(PredictorError::config("data", "needs at least one training sample"));
    }
    let started = Instant::now();
    tch::set_num_threads(1);
    let targets = training_targets(&config, data);
    let inputs: Vec<f32> =
        (0..data.len()).flat_map(|i| config.input_features(data.history(i), data.lane_centers[i])).collect();
    (config.input_mean, config.input_std) = feature_stats(&inputs, config.feature_count());
    let (target_mean, target_std) = feature_stats(&targets, 2);
    (config.target_mean, config.target_std) = ([target_mean[0], target_mean[1]], [target_std[0], target_std[1]]);
    let net = TchNetwork::new(config.clone(), tc.seed);
    let mut opt = nn::Adam::default()
        .build(&net.vs, tc.learning_rate)
        .map_err(|e| PredictorError::config("learning_rate", format!("the optimiser refused it: {e}")))?;
    let mut rng = ChaCha8Rng::seed_from_u64(tc.seed);
    let mut order: Vec<usize> = (0..data.len()).collect();
    let batches_per_epoch = data.len().div_ceil(tc.batch_size.max(1));
    let total = batches_per_epoch * tc.epochs;
    let target_std = Tensor::from_slice(&config.target_std).view([1, 1, 2]);
    let mut train_rmse = Vec::with_capacity(total);
    let mut lr = tc.learning_rate;
    for _ in 0..tc.epochs {
        order.shuffle(&mut rng);
        for batch in order.chunks(tc.batch_size.max(1)) {
            let x = normalised(&inputs, &config.input_mean, &config.input_std, config.history_len, batch);
            let y = normalised(&targets, &config.target_mean, &config.target_std, config.future_len, batch);
            let error = net.forward(&x) - &y;
            let loss = error.square().mean(Kind::Float);
            if tc.grad_clip > 0.0 {
                opt.backward_step_clip_norm(&loss, tc.grad_clip);
            } else {
                opt.backward_step(&loss);
            }
            let rmse_m =
                f64::try_from((error.detach() * &target_std).square().mean(Kind::Float).sqrt()).unwrap_or(f64::NAN);
            train_rmse.push(rmse_m);
            on_iteration(train_rmse.len(), total, rmse_m);
        }
        lr *= tc.lr_decay_per_epoch;
        opt.set_lr(lr);
    }
    let weights = net.export();
    if weights.tensors.values().any(|(_, values)| values.iter().any(|v| !v.is_finite())) {
        return Err(PredictorError::config(
            "learning_rate",
            format!(
                "training diverged: the weights are not finite after {} iterations; try a lower rate",
                train_rmse.len()
            ),
        ));
    }
    Ok(TrainOutcome { weights, train_rmse, wall_time_s: started.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::paper_dataset;
    use crate::GruPredictor;
    use rand::Rng;

    /// The pure-Rust forward pass equals tch's on random inputs, for both architectures.
    #[test]
    fn pure_rust_inference_matches_tch_forward() {
        // Raw network outputs are compared, so the seq2seq's input and output transforms are switched off
        // here (plain arithmetic around the network, covered by the predictor tests).
        for config in [
            GruConfig::paper(),
            GruConfig { residual_over_constant_velocity: false, input_displacements: false, ..GruConfig::seq2seq(32) },
        ] {
            let mut config = config;
            config.input_mean = vec![0.3, -0.2];
            config.input_std = vec![2.0, 0.5];
            config.target_mean = [1.0, 0.1];
            config.target_std = [3.0, 0.7];
            let net = TchNetwork::new(config.clone(), 3);
            let rust = GruPredictor::from_weights(&net.export()).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let batch = 5;
            let raw: Vec<Vec<[f32; 2]>> = (0..batch)
                .map(|_| (0..30).map(|_| [rng.random_range(-20.0..5.0), rng.random_range(-3.0..3.0)]).collect())
                .collect();
            let flat: Vec<f32> = raw.iter().flatten().flatten().copied().collect();
            let idx: Vec<usize> = (0..batch).collect();
            let x = normalised(&flat, &config.input_mean, &config.input_std, 30, &idx);
            let y = net.forward(&x);
            let y: Vec<f32> = Vec::try_from(y.flatten(0, -1)).unwrap();
            let refs: Vec<&[[f32; 2]]> = raw.iter().map(|v| v.as_slice()).collect();
            let ours = rust.forward_calibrated(&refs, &[]).unwrap();
            let mut worst = 0.0f32;
            for b in 0..batch {
                for k in 0..30 {
                    for d in 0..2 {
                        let theirs = y[(b * 30 + k) * 2 + d] * config.target_std[d] + config.target_mean[d];
                        worst = worst.max((theirs - ours[b][k][d]).abs());
                    }
                }
            }
            assert!(worst <= 1e-5, "{:?}: max abs difference {worst}", config.architecture);
        }
    }

    #[test]
    fn a_setting_that_would_train_to_nan_is_refused_by_name_before_any_work() {
        assert_eq!(TrainConfig::default().validate(), Ok(()));
        let base = TrainConfig::default;
        for (tc, field) in [
            (TrainConfig { learning_rate: f64::NAN, ..base() }, "learning_rate"),
            (TrainConfig { learning_rate: f64::INFINITY, ..base() }, "learning_rate"),
            (TrainConfig { learning_rate: 0.0, ..base() }, "learning_rate"),
            (TrainConfig { lr_decay_per_epoch: f64::NAN, ..base() }, "lr_decay_per_epoch"),
            (TrainConfig { lr_decay_per_epoch: 0.0, ..base() }, "lr_decay_per_epoch"),
            (TrainConfig { lr_decay_per_epoch: 5.0, ..base() }, "lr_decay_per_epoch"),
            (TrainConfig { grad_clip: -1.0, ..base() }, "grad_clip"),
            (TrainConfig { epochs: 0, ..base() }, "epochs"),
            (TrainConfig { batch_size: 0, ..base() }, "batch_size"),
        ] {
            let err = train(GruConfig::seq2seq(4), &paper_dataset(0).train, &tc, |_, _, _| panic!("no iteration runs"))
                .err()
                .unwrap_or_else(|| panic!("{tc:?} was accepted"));
            assert!(matches!(&err, PredictorError::InvalidConfig { field: f, .. } if f == field), "{tc:?}: {err}");
        }
    }

    #[test]
    fn a_diverging_run_is_an_error_not_a_model() {
        let small = paper_dataset(0).train.select(&(0..64).collect::<Vec<_>>());
        let tc =
            TrainConfig { epochs: 1, batch_size: 32, learning_rate: 1e30, grad_clip: 0.0, ..TrainConfig::default() };
        let err = train(GruConfig::seq2seq(4), &small, &tc, |_, _, _| {}).expect_err("weights of 1e30 steps");
        assert!(err.to_string().contains("diverged"), "{err}");
    }

    #[test]
    fn short_training_run_reduces_the_loss() {
        let split = paper_dataset(0);
        let small = split.train.select(&(0..600).collect::<Vec<_>>());
        let tc = TrainConfig { epochs: 4, batch_size: 64, ..TrainConfig::default() };
        let outcome = train(GruConfig::seq2seq(16), &small, &tc, |_, _, _| {}).unwrap();
        let first: f64 = outcome.train_rmse[..5].iter().sum::<f64>() / 5.0;
        let last: f64 = outcome.train_rmse[outcome.train_rmse.len() - 5..].iter().sum::<f64>() / 5.0;
        assert!(last < 0.5 * first, "training RMSE {first} -> {last}");
    }
}
