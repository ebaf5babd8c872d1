//! `lanechange dataset`: writes the paper's or the augmented trajectory data set (paths, windows, split) as JSON.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use predictor::dataset::{paper_dataset, paper_paths};
use serde::Serialize;

#[derive(Args)]
pub struct DatasetArgs {
    /// The paper's data set (301 lane-change paths, 6622 windows, 3973 / 2649 split).
    #[arg(long)]
    paper: bool,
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
    paths: usize,
    points_per_path: usize,
    samples: usize,
    train: usize,
    test: usize,
}

pub fn run(args: DatasetArgs) -> anyhow::Result<()> {
    if !args.paper {
        bail!("only `--paper` is available here; the augmented set is built by `lanechange train-predictor --data augmented`");
    }
    let paths = paper_paths();
    let split = paper_dataset(args.seed);
    let summary = Summary {
        paths: paths.len(),
        points_per_path: paths[0].points().len(),
        samples: split.train.len() + split.test.len(),
        train: split.train.len(),
        test: split.test.len(),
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
