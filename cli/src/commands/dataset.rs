//! `lanechange dataset`: a predictor training data set by name (the paper's, the augmented or the shipped
//! model's closed-loop set): its summary with the training split's fingerprint, or the split as JSON.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use predictor::dataset::Calibration;
use predictor::GruPredictor;
use serde::Serialize;

use crate::npz::{write_npz, NpyArray};
use crate::training_data::{training_split, DataChoice};
use predictor::dataset::Split;

#[derive(Args)]
pub struct DatasetArgs {
    /// The paper's data set (301 lane-change paths, 6622 windows, 3973 / 2649 split); same as `--data paper`.
    #[arg(long, conflicts_with = "data")]
    paper: bool,
    /// Which data set (`lanechange train-predictor --data`).
    #[arg(long, value_enum, default_value = "paper")]
    data: DataChoice,
    /// Windows calibrated as the shipped model's (last observed point) instead of the paper's (splitting
    /// point `x`); the paper's data set only (the others are always calibrated on the last point).
    #[arg(long)]
    last_point_calibration: bool,
    /// Print a JSON summary (data, samples, train, test, train_digest, matches_shipped_model).
    #[arg(long)]
    summary: bool,
    /// Write the split: `.json` as {"train": Dataset, "test": Dataset} (each with `spec`, `calibration`,
    /// `histories` and `futures` as flat x, y pairs in metres); `.npz` (numpy.load) as the arrays
    /// `{train,test}_histories` (samples x M x 2), `{train,test}_futures` (samples x F x 2) and
    /// `{train,test}_lane_centers` (samples), metres in the calibrated frame, plus `dt_s`, `lane_count`,
    /// `lane_width_m` and `calibration`.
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
        let write = || -> anyhow::Result<()> {
            if out.extension().is_some_and(|e| e.eq_ignore_ascii_case("npz")) {
                write_split_npz(&split, std::fs::File::create(&out)?)
            } else {
                Ok(std::fs::write(&out, serde_json::to_string(&split)?)?)
            }
        };
        write().with_context(|| format!("cannot write {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

/// The split as `.npz` arrays (see `--out`).
fn write_split_npz(split: &Split, file: std::fs::File) -> anyhow::Result<()> {
    let spec = split.train.spec;
    let mut arrays = Vec::new();
    for (part, data) in [("train", &split.train), ("test", &split.test)] {
        let n = data.len();
        arrays.push((
            format!("{part}_histories"),
            NpyArray::F32 { shape: vec![n, spec.history, 2], values: &data.histories },
        ));
        arrays
            .push((format!("{part}_futures"), NpyArray::F32 { shape: vec![n, spec.future, 2], values: &data.futures }));
        arrays.push((format!("{part}_lane_centers"), NpyArray::F32 { shape: vec![n], values: &data.lane_centers }));
    }
    let calibration = serde_json::to_value(split.train.calibration)?.as_str().unwrap_or_default().to_owned();
    arrays.push(("dt_s".into(), NpyArray::F64Scalar(predictor::dataset::SAMPLE_DT_S)));
    arrays.push(("lane_count".into(), NpyArray::I64Scalar(split.train.lanes.lane_count as i64)));
    arrays.push(("lane_width_m".into(), NpyArray::F64Scalar(split.train.lanes.lane_width)));
    arrays.push(("calibration".into(), NpyArray::Text(calibration)));
    write_npz(std::io::BufWriter::new(file), &arrays)
}
