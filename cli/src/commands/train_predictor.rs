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

/// An error whose message has been printed already: `main` ends with its exit code and prints nothing.
#[derive(Debug)]
pub struct ExitWith(pub u8);

impl std::fmt::Display for ExitWith {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "exit code {}", self.0)
    }
}

impl std::error::Error for ExitWith {}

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
        Some(code) => Err(ExitWith(u8::try_from(code).unwrap_or(1)).into()),
        None => bail!("lanechange-train was stopped ({status})"),
    }
}
