//! `lanechange-train`: builds the data set, trains a GRU with tch, evaluates it with the pure-Rust
//! predictor against constant velocity, and writes the weights, metrics and the paper's Fig. 1 and 2.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Parser, ValueEnum};
use predictor::evaluation::{constant_velocity_predictions, gru_predictions, AccuracyReport};
use predictor::train::{train, TrainConfig};
use predictor::{GruConfig, GruPredictor, TrainingDataRecord};
use serde::Serialize;

use crate::training_data::{training_split, DataChoice};
use crate::{plot, progress};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelChoice {
    /// The paper's layer stack.
    Paper,
    /// Encoder-decoder.
    Seq2seq,
}

/// Most passes over the training data of one run: bounds its time (the `--epochs` help states it).
pub const MAX_EPOCHS: u64 = 100_000;

/// Train a GRU trajectory predictor.
#[derive(Parser)]
#[command(name = "lanechange train-predictor", version)]
pub struct TrainArgs {
    #[arg(long, value_enum, default_value = "paper")]
    pub data: DataChoice,
    #[arg(long, value_enum, default_value = "seq2seq")]
    pub model: ModelChoice,
    /// Passes over the training data, 1 ..= 100,000.
    #[arg(long, default_value_t = 30, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_EPOCHS))]
    pub epochs: usize,
    /// Seed of the data split, the initialisation and the mini-batch order.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder: model.safetensors, metrics.json, training_curve.png, test_rmse_hist.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Hidden size of the seq2seq encoder and decoder, 1 ..= 1024.
    #[arg(long, default_value_t = 32, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=predictor::MAX_HIDDEN as u64))]
    pub hidden: usize,
    #[arg(long, default_value_t = 132, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1_000_000))]
    pub batch_size: usize,
    /// Adam's learning rate, a finite number > 0.
    #[arg(long, default_value_t = 0.01, value_parser = learning_rate)]
    pub learning_rate: f64,
    /// The seq2seq model also reads each history point's offset from the lane centre of the last
    /// observed point (road-aware; needs the road at run time). The shipped model does.
    #[arg(long)]
    pub lane_offset_input: bool,
    /// Average each seq2seq prediction with the mirror image of its mirrored history's (reflection about
    /// the lane centre; exact lateral symmetry whatever the network's bias). The shipped model does.
    #[arg(long)]
    pub lateral_mirror_averaging: bool,
    /// Learning-rate factor applied after every epoch. Default: 1 (constant, as in the paper) for the
    /// paper model, 0.88 for seq2seq (0.01 -> 2e-4 over 30 epochs).
    #[arg(long, value_parser = decay_factor)]
    pub lr_decay: Option<f64>,
}

/// `--learning-rate`: a rate `TrainConfig::validate` accepts.
fn learning_rate(text: &str) -> Result<f64, String> {
    accepted(text, |tc, rate| tc.learning_rate = rate)
}

/// `--lr-decay`: a factor `TrainConfig::validate` accepts.
fn decay_factor(text: &str) -> Result<f64, String> {
    accepted(text, |tc, decay| tc.lr_decay_per_epoch = decay)
}

/// The number in `text` if `TrainConfig::validate` accepts the default config with it `set`, so that a
/// flag and the library share one rule.
fn accepted(text: &str, set: impl Fn(&mut TrainConfig, f64)) -> Result<f64, String> {
    let value = text.parse::<f64>().map_err(|e| e.to_string())?;
    let mut tc = TrainConfig::default();
    set(&mut tc, value);
    tc.validate().map(|()| value).map_err(|e| reason_of(&e))
}

/// The rule a config error states, without the field (clap names the flag).
fn reason_of(e: &predictor::PredictorError) -> String {
    match e {
        predictor::PredictorError::InvalidConfig { reason, .. } => reason.clone(),
        other => other.to_string(),
    }
}

#[derive(Serialize)]
struct Metrics<'a> {
    data: DataChoice,
    model: ModelChoice,
    epochs: usize,
    seed: u64,
    train_samples: usize,
    test_samples: usize,
    iterations: usize,
    wall_time_s: f64,
    train_rmse: &'a [f64],
    test_rmse: f64,
    test_rmse_per_sample: &'a [f64],
    test_rmse_at_s: At,
    cv_test_rmse: f64,
    cv_test_rmse_per_sample: &'a [f64],
    cv_test_rmse_at_s: At,
}

#[derive(Serialize)]
struct At {
    #[serde(rename = "1")]
    one: f64,
    #[serde(rename = "2")]
    two: f64,
    #[serde(rename = "3")]
    three: f64,
}

impl From<[f64; 3]> for At {
    fn from(a: [f64; 3]) -> Self {
        Self { one: a[0], two: a[1], three: a[2] }
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let config = match args.model {
        ModelChoice::Paper if args.lane_offset_input || args.lateral_mirror_averaging => {
            anyhow::bail!("--lane-offset-input and --lateral-mirror-averaging are seq2seq options (the paper stack stays the paper's)")
        }
        ModelChoice::Paper => GruConfig::paper(),
        ModelChoice::Seq2seq => {
            let config = GruConfig {
                lateral_mirror_averaging: args.lateral_mirror_averaging,
                ..GruConfig::seq2seq(args.hidden)
            };
            if args.lane_offset_input {
                config.with_lane_offset_input()
            } else {
                config
            }
        }
    };
    config.validate()?;
    let split = training_split(args.data, config.calibration, args.seed)?;
    eprintln!("training on {} samples, testing on {}", split.train.len(), split.test.len());
    let tc = TrainConfig {
        epochs: args.epochs,
        batch_size: args.batch_size,
        learning_rate: args.learning_rate,
        lr_decay_per_epoch: args.lr_decay.unwrap_or(match args.model {
            ModelChoice::Paper => 1.0,
            ModelChoice::Seq2seq => 0.88,
        }),
        seed: args.seed,
        ..TrainConfig::default()
    };
    let bar = progress::bar(1, "training");
    let outcome = train(config, &split.train, &tc, |i, total, rmse| {
        bar.set_length(total as u64);
        bar.set_position(i as u64);
        bar.set_message(format!("rmse {rmse:.4}"));
    })?;
    bar.finish_and_clear();

    let mut weights = outcome.weights;
    weights.training_data = Some(TrainingDataRecord {
        data: args.data.to_possible_value().map_or_else(String::new, |v| v.get_name().to_string()),
        seed: args.seed,
        train_samples: split.train.len(),
        train_digest: split.train.digest(),
    });
    let predictor = GruPredictor::from_weights(&weights)?;
    let future_len = predictor.config().future_len;
    let dt = predictor.config().dt_s;
    let gru =
        AccuracyReport::from_errors(&gru_predictions(&predictor, &split.test)?, &split.test.futures, future_len, dt);
    let cv =
        AccuracyReport::from_errors(&constant_velocity_predictions(&split.test), &split.test.futures, future_len, dt);

    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    weights.save(&args.out.join("model.safetensors"))?;
    let metrics = Metrics {
        data: args.data,
        model: args.model,
        epochs: args.epochs,
        seed: args.seed,
        train_samples: split.train.len(),
        test_samples: split.test.len(),
        iterations: outcome.train_rmse.len(),
        wall_time_s: outcome.wall_time_s,
        train_rmse: &outcome.train_rmse,
        test_rmse: gru.rmse,
        test_rmse_per_sample: &gru.rmse_per_sample,
        test_rmse_at_s: gru.rmse_at_s.into(),
        cv_test_rmse: cv.rmse,
        cv_test_rmse_per_sample: &cv.rmse_per_sample,
        cv_test_rmse_at_s: cv.rmse_at_s.into(),
    };
    write_json(&args.out.join("metrics.json"), &metrics)?;
    let name = format!("{:?} model, {:?} data", args.model, args.data).to_lowercase();
    plot::training_curve(
        &outcome.train_rmse,
        &format!("Training RMSE per iteration ({name})"),
        &args.out.join("training_curve.png"),
    )?;
    plot::rmse_histogram(
        &gru.rmse_per_sample,
        &cv.rmse_per_sample,
        &format!("Per-sample test RMSE ({name})"),
        &args.out.join("test_rmse_hist.png"),
    )?;
    println!(
        "{name}: {} iterations in {:.1} s; test RMSE {:.4} m (at 1/2/3 s: {:.4} / {:.4} / {:.4}); constant velocity {:.4} m (3 s: {:.4})",
        outcome.train_rmse.len(),
        outcome.wall_time_s,
        gru.rmse,
        gru.rmse_at_s[0],
        gru.rmse_at_s[1],
        gru.rmse_at_s[2],
        cv.rmse,
        cv.rmse_at_s[2]
    );
    println!("wrote {}", args.out.display());
    Ok(())
}

fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(value)?)
        .with_context(|| format!("cannot write {}", path.display()))
}
