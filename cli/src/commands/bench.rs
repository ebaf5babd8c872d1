use std::time::Instant;

use clap::Args;
use controller::{ControlInput, Mpc, MpcRequest};
use env::{DriverKind, SimConfig, Simulation};
use predictor::GruPredictor;
use serde::Serialize;

use crate::commands::paper::{run_paper, PredictorChoice};
use crate::progress;

#[derive(Args)]
pub struct BenchArgs {
    /// Timed repetitions per measurement.
    #[arg(long, default_value_t = 3000)]
    repetitions: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Medians on this machine, microseconds.
#[derive(Serialize)]
struct BenchResult {
    mpc_ev_us: f64,
    mpc_tv_us: f64,
    sim_step_us: f64,
    sim_steps_per_s: f64,
    /// One GRU prediction (pure Rust, shipped model).
    gru_us: f64,
    /// 64 GRU predictions at once, per prediction.
    gru_batch64_us_per_sample: f64,
    repetitions: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let reps = args.repetitions.max(10);
    let bar = progress::bar(4 * reps as u64 + (reps / 16) as u64, "benchmark");
    // Realistic problem data: the states and predictions of the paper scenario, cycled.
    let paper = run_paper(SimConfig::default(), PredictorChoice::Gru, 11)?;
    let config = SimConfig::default();

    let mut ev_mpc = Mpc::new(config.ev_mpc.clone())?;
    let mut ev_times = Vec::with_capacity(reps);
    for i in 0..reps {
        let k = i % paper.len();
        let request = MpcRequest::new(paper.ev_states[k], 7.875, 20.0).with_tv_positions(&paper.tv_predictions[k]);
        let t = Instant::now();
        ev_mpc.solve(&request)?;
        ev_times.push(t.elapsed().as_secs_f64() * 1e6);
        bar.inc(1);
    }

    let mut tv_mpc = Mpc::new(config.tv_mpc.clone())?;
    let mut tv_times = Vec::with_capacity(reps);
    for i in 0..reps {
        let request = MpcRequest::new(paper.tv_states[i % paper.len()], 7.875, 20.0);
        let t = Instant::now();
        tv_mpc.solve(&request)?;
        tv_times.push(t.elapsed().as_secs_f64() * 1e6);
        bar.inc(1);
    }

    // One 0.2 s step with the TV driven by its MPC and a fixed EV action.
    let mut sim = Simulation::with_drivers(config, DriverKind::External, DriverKind::Mpc)?;
    let mut episode = 0;
    sim.reset(Some(episode))?;
    let ev_action = Some(ControlInput::new(0.0, 0.0));
    let mut step_times = Vec::with_capacity(reps);
    for _ in 0..reps {
        if sim.is_terminated() || sim.steps_taken() >= 50 {
            episode += 1;
            sim.reset(Some(episode))?;
        }
        let t = Instant::now();
        sim.step(ev_action, None)?;
        step_times.push(t.elapsed().as_secs_f64() * 1e6);
        bar.inc(1);
    }
    // GRU inference on the TV histories of the paper scenario's first step, one and 64 at a time.
    let gru = GruPredictor::shipped();
    let history: Vec<[f64; 2]> = (0..30).map(|i| [36.0 - 1.8 * (29 - i) as f64, 2.625]).collect();
    let mut gru_times = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        gru.predict_batch(&[&history])?;
        gru_times.push(t.elapsed().as_secs_f64() * 1e6);
        bar.inc(1);
    }
    let batch: Vec<&[[f64; 2]]> = vec![history.as_slice(); 64];
    let mut batch_times = Vec::with_capacity(reps / 16);
    for _ in 0..(reps / 16).max(5) {
        let t = Instant::now();
        gru.predict_batch(&batch)?;
        batch_times.push(t.elapsed().as_secs_f64() * 1e6 / 64.0);
        bar.inc(1);
    }
    bar.finish_and_clear();

    let sim_step_us = median(step_times);
    let result = BenchResult {
        mpc_ev_us: median(ev_times),
        mpc_tv_us: median(tv_times),
        sim_step_us,
        sim_steps_per_s: 1e6 / sim_step_us,
        gru_us: median(gru_times),
        gru_batch64_us_per_sample: median(batch_times),
        repetitions: reps,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        println!("medians over {reps} repetitions:");
        println!("  EV MPC call (with safety)   {:8.1} us", result.mpc_ev_us);
        println!("  TV MPC call                 {:8.1} us", result.mpc_tv_us);
        println!("  simulation step (TV-MPC)    {:8.1} us  ({:.0} steps/s)", result.sim_step_us, result.sim_steps_per_s);
        println!("  GRU prediction              {:8.1} us", result.gru_us);
        println!("  GRU prediction, batch of 64 {:8.1} us per prediction", result.gru_batch64_us_per_sample);
    }
    Ok(())
}
