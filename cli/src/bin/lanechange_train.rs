//! `lanechange-train`: the GRU trainer (links libtorch; `lanechange train-predictor` runs it).

use std::process::ExitCode;

use clap::Parser;
use lanechange_cli::training::{run, TrainArgs};

fn main() -> ExitCode {
    match run(TrainArgs::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
