//! `lanechange`: run the paper scenario, solve single MPC problems, evaluate drivers and benchmark.

mod commands;
mod plot;
mod progress;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "lanechange", version, about = "LaneChangeMPC: GRU/MPC highway lane-change simulation (Dang et al. 2023)")]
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
    /// Measure MPC solve and simulation step times on this machine (medians).
    Bench(commands::bench::BenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Paper(a) => commands::paper::run(a),
        Command::Mpc(a) => commands::mpc::run(a),
        Command::Evaluate(a) => commands::evaluate::run(a),
        Command::Bench(a) => commands::bench::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
