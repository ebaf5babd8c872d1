//! `lanechange train-predictor`: runs the tch trainer binary `lanechange-train` (kept separate so `lanechange` never links libtorch).

use std::process::Command;

use anyhow::{bail, Context};
use clap::Args;

#[derive(Args)]
pub struct TrainPredictorArgs {
    /// Arguments for `lanechange-train` (see `lanechange train-predictor --help`).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<String>,
}

/// Runs the trainer binary that sits next to this one; it links libtorch, which `lanechange` must not.
pub fn run(args: TrainPredictorArgs) -> anyhow::Result<()> {
    let me = std::env::current_exe().context("cannot locate the lanechange binary")?;
    let trainer = me.with_file_name("lanechange-train");
    if !trainer.exists() {
        bail!(
            "{} is not built: run `bash scripts/setup.sh` (it installs torch==2.13.0 into .venv and builds the trainer \
             with `cargo build --release -p lanechange --features train --bin lanechange-train`)",
            trainer.display()
        );
    }
    let status = Command::new(&trainer)
        .args(&args.args)
        .status()
        .with_context(|| format!("cannot run {}", trainer.display()))?;
    match status.code() {
        Some(0) => Ok(()),
        // The trainer has printed its own error: end with its exit code, adding nothing.
        Some(code) => std::process::exit(code),
        None => bail!("lanechange-train was stopped ({status})"),
    }
}
