//! `lanechange dataset`: a predictor training data set by name (the paper's, the augmented or the shipped
//! model's closed-loop set): its summary with the training split's fingerprint, or the split as JSON.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use predictor::dataset::Calibration;
use predictor::GruPredictor;
use serde::Serialize;

use crate::training_data::{training_split, DataChoice};

#[derive(Args)]
pub struct DatasetArgs {
    /// The paper's data set (301 lane-change paths, 6622 windows, 3973 / 2649 split); same as `--data paper`.
    #[arg(long)]
    paper: bool,
    /// Which data set (`lanechange train-predictor --data`).
    #[arg(long, value_enum, default_value = "paper")]
    data: DataChoice,
    /// Windows calibrated as the shipped model's (last observed point) instead of the paper's (splitting
    /// point `x`); the paper's data set only (the others are always calibrated on the last point).
    #[arg(long)]
    last_point_calibration: bool,
    /// Print a JSON summary (paths, points_per_path, samples, train, test).
    #[arg(long)]
    summary: bool,
    /// Write the split as JSON: {"train": Dataset, "test": Dataset}, each with `spec`, `calibration`,
    /// `histories` and `futures` (flat x, y pairs in metres, samples x points x 2).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seed of the 6:4 shuffle.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Serialize)]
struct Summary {
    data: DataChoice,
    samples: usize,
    train: usize,
    test: usize,
    /// `Dataset::digest` of the training split: the fingerprint a trained model stores.
    train_digest: String,
    /// Whether it equals the one in the shipped model's metadata (trained on this data set and seed).
    matches_shipped_model: bool,
}

pub fn run(args: DatasetArgs) -> anyhow::Result<()> {
    let data = if args.paper { DataChoice::Paper } else { args.data };
    let calibration = match data {
        DataChoice::Paper if !args.last_point_calibration => Calibration::SplittingPointX,
        _ => Calibration::LastObservedXy,
    };
    let split = training_split(data, calibration, args.seed)?;
    let train_digest = split.train.digest();
    let shipped = GruPredictor::shipped_weights().training_data;
    let summary = Summary {
        data,
        samples: split.train.len() + split.test.len(),
        train: split.train.len(),
        test: split.test.len(),
        matches_shipped_model: shipped.is_some_and(|r| r.train_digest == train_digest),
        train_digest,
    };
    if args.summary || args.out.is_none() {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    if let Some(out) = args.out {
        std::fs::write(&out, serde_json::to_string(&split)?).with_context(|| format!("cannot write {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}
