//! `lanechange paper`: the paper scenario (Sec. IV-B) with a chosen EV predictor; its JSON and its Fig. 3-style plot.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, ValueEnum};
use env::{rollout, DriverKind, MpcDriver, Role, Scenario, SimConfig, Simulation, Trajectory};
use predictor::GruPredictor;

use crate::plot;

#[derive(Clone, Copy, ValueEnum)]
pub enum PredictorChoice {
    /// The shipped GRU (the paper's method).
    Gru,
    /// Constant-velocity prediction (the conventional method).
    Cv,
    /// The TV's true future (upper bound).
    Oracle,
}

#[derive(Args)]
pub struct PaperArgs {
    /// Output folder for paper_scenario.json and paper_scenario.png.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// TV predictor used by the EV's MPC.
    #[arg(long, value_enum, default_value = "gru")]
    predictor: PredictorChoice,
    /// Number of 0.2 s control periods (the paper shows 11), at most 100,000.
    #[arg(long, default_value_t = 11, value_parser = super::episode_steps())]
    steps: usize,
    /// Optional SimConfig JSON (any field; missing fields take the paper's values).
    #[arg(long)]
    config: Option<PathBuf>,
    /// GRU weight file for `--predictor gru` (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Replay the randomised scenario of this seed (as `lanechange evaluate` draws it) instead of the
    /// paper's, e.g. to look at an evaluation episode.
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    ev: super::EvMpcArgs,
}

pub fn run_paper(config: SimConfig, predictor: PredictorChoice, steps: usize) -> anyhow::Result<Trajectory> {
    run_episode(config, predictor, steps, None, None)
}

/// The paper scenario, or the randomised scenario of `seed`, with the EV's `predictor`.
fn run_episode(
    config: SimConfig,
    predictor: PredictorChoice,
    steps: usize,
    model: Option<&Path>,
    seed: Option<u64>,
) -> anyhow::Result<Trajectory> {
    let ev = match predictor {
        PredictorChoice::Gru => DriverKind::GruMpc,
        PredictorChoice::Cv => DriverKind::CvMpc,
        PredictorChoice::Oracle => DriverKind::OracleMpc,
    };
    let mut sim = Simulation::with_drivers(config.clone(), ev, DriverKind::Mpc)?;
    if let (PredictorChoice::Gru, Some(path)) = (predictor, model) {
        let gru = GruPredictor::load(path)?;
        sim.set_driver(Role::Ev, Some(Box::new(MpcDriver::with_predictor(config.mpc(Role::Ev), Box::new(gru))?)))?;
    }
    match seed {
        Some(seed) => sim.reset(Some(seed))?,
        None => sim.reset_to(Scenario::paper())?,
    };
    Ok(rollout(&mut sim, steps)?)
}

pub fn run(args: PaperArgs) -> anyhow::Result<()> {
    let mut config: SimConfig = match &args.config {
        Some(path) => super::read_json(path)?,
        None => SimConfig::default(),
    };
    args.ev.apply(&mut config)?;
    if args.model.is_some() && !matches!(args.predictor, PredictorChoice::Gru) {
        anyhow::bail!("--model needs --predictor gru");
    }
    let trajectory = run_episode(config, args.predictor, args.steps, args.model.as_deref(), args.seed)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let json_path = args.out.join("paper_scenario.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&trajectory)?)?;
    let png_path = args.out.join("paper_scenario.png");
    plot::paper_figure(&trajectory, &png_path)?;

    let speeds: Vec<f64> = trajectory.ev_states.iter().map(|s| s.v).collect();
    let min_speed = speeds.iter().copied().fold(f64::INFINITY, f64::min);
    let tv_final = trajectory.tv_states.last().expect("start state is always present");
    let name = args.seed.map_or_else(|| "Paper scenario".to_string(), |s| format!("Scenario of seed {s}"));
    println!(
        "{name} ({} steps of {} s, EV driver {}, TV driver {})",
        trajectory.len(),
        trajectory.dt,
        trajectory.ev_driver,
        trajectory.tv_driver
    );
    println!("  collision:              {}", trajectory.collision);
    println!("  off the road:           {}", trajectory.off_road);
    println!("  min ellipse value:      {:.3}", trajectory.min_ellipse_value);
    println!("  min rectangle distance: {:.3} m", trajectory.min_distance_m);
    println!("  EV speed: start {:.2}, min {:.2}, end {:.2} m/s", speeds[0], min_speed, speeds[speeds.len() - 1]);
    println!("  TV final lateral position: {:.3} m", tv_final.y);
    println!("  wrote {} and {}", json_path.display(), png_path.display());
    Ok(())
}
