//! `lanechange`: the command line's entry point; each subcommand (paper scenario, single MPC solves, evaluation,
//! interaction studies, benchmarks, data sets, predictions, predictor training) lives in `commands`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use lanechange_cli::commands;

#[derive(Parser)]
#[command(
    name = "lanechange",
    version,
    about = "LaneChangeMPC: GRU/MPC highway lane-change simulation (Dang et al. 2023)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's two-vehicle scenario (Sec. IV-B) and write its JSON and Fig. 3 style plot.
    Paper(commands::paper::PaperArgs),
    /// Solve one MPC problem given as JSON and print the solution as JSON.
    Mpc(commands::mpc::MpcArgs),
    /// Run a pair of drivers over N seeded randomised episodes and print summary metrics.
    Evaluate(commands::evaluate::EvaluateArgs),
    /// Every EV driver with each hedge against every TV driver (reactive and game TVs included).
    Interaction(commands::interaction::InteractionArgs),
    /// Measure MPC solve, simulation step and GRU inference times on this machine (medians).
    Bench(commands::bench::BenchArgs),
    /// Build a predictor training data set (the paper's, the augmented or the closed-loop one); print its
    /// summary or write it.
    Dataset(commands::dataset::DatasetArgs),
    /// Predict a TV's future from its last 30 positions with a GRU model (default: the shipped one).
    Predict(commands::predict::PredictArgs),
    /// Train a GRU predictor with tch (runs the `lanechange-train` binary built beside this one).
    #[command(disable_help_flag = true)]
    TrainPredictor(commands::train_predictor::TrainPredictorArgs),
}

/// Lets the process end quietly when the reader of its output goes away (`lanechange mpc ... | head`), as
/// Unix tools do: Rust starts with SIGPIPE ignored, so a print to the closed pipe would panic instead.
fn end_quietly_on_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: restoring a signal's default disposition at the start of `main`, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    end_quietly_on_closed_pipe();
    let cli = Cli::parse();
    if let Err(e) = env::threads::configure_global_pool() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Paper(a) => commands::paper::run(a),
        Command::Mpc(a) => commands::mpc::run(a),
        Command::Evaluate(a) => commands::evaluate::run(a),
        Command::Interaction(a) => commands::interaction::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Dataset(a) => commands::dataset::run(a),
        Command::Predict(a) => commands::predict::run(a),
        Command::TrainPredictor(a) => commands::train_predictor::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => match e.downcast_ref::<commands::train_predictor::ExitWith>() {
            Some(exit) => ExitCode::from(exit.0),
            None => {
                eprintln!("error: {e:#}");
                ExitCode::from(2)
            }
        },
    }
}
