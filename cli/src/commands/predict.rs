//! `lanechange predict`: a predictor's output for a history given as JSON.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use predictor::{GruPredictor, LaneLayout};
use serde::{Deserialize, Serialize};

#[derive(Args)]
pub struct PredictArgs {
    /// JSON {"history": [[x, y] x 30], "lanes": {"lane_count": 3, "lane_width": 5.25}}: positions 0.1 s
    /// apart, oldest first, absolute coordinates (m); `lanes` (the road) is optional, default the paper's.
    #[arg(long)]
    history: PathBuf,
    /// safetensors weight file (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    history: Vec<[f64; 2]>,
    #[serde(default)]
    lanes: LaneLayout,
}

#[derive(Serialize)]
struct Output {
    /// 30 positions 0.1 s apart, the first 0.1 s after the last history point, same frame as the input.
    future: Vec<[f64; 2]>,
}

pub fn run(args: PredictArgs) -> anyhow::Result<()> {
    let input: Input = super::read_json(&args.history)?;
    let predictor = match &args.model {
        Some(path) => GruPredictor::load(path)?,
        None => GruPredictor::shipped(),
    };
    let m = predictor.config().history_len;
    if input.history.len() != m {
        bail!("`history` must hold {m} points, got {}", input.history.len());
    }
    let future = predictor.predict_batch(&[&input.history], Some(&input.lanes))?.remove(0);
    println!("{}", serde_json::to_string_pretty(&Output { future })?);
    Ok(())
}
