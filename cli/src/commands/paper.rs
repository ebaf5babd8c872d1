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
    /// Number of 0.2 s control periods (the paper shows 11).
    #[arg(long, default_value_t = 11)]
    steps: usize,
    /// Optional SimConfig JSON (any field; missing fields take the paper's values).
    #[arg(long)]
    config: Option<PathBuf>,
    /// GRU weight file for `--predictor gru` (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
}

pub fn run_paper(config: SimConfig, predictor: PredictorChoice, steps: usize) -> anyhow::Result<Trajectory> {
    run_paper_with_model(config, predictor, steps, None)
}

fn run_paper_with_model(config: SimConfig, predictor: PredictorChoice, steps: usize, model: Option<&Path>) -> anyhow::Result<Trajectory> {
    let ev = match predictor {
        PredictorChoice::Gru => DriverKind::GruMpc,
        PredictorChoice::Cv => DriverKind::CvMpc,
        PredictorChoice::Oracle => DriverKind::OracleMpc,
    };
    let mut sim = Simulation::with_drivers(config.clone(), ev, DriverKind::Mpc)?;
    if let (PredictorChoice::Gru, Some(path)) = (predictor, model) {
        let gru = GruPredictor::load(path)?;
        sim.set_driver(Role::Ev, Some(Box::new(MpcDriver::with_predictor(config.mpc(Role::Ev), Box::new(gru))?)));
    }
    sim.reset_to(Scenario::paper())?;
    Ok(rollout(&mut sim, steps)?)
}

pub fn run(args: PaperArgs) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(path) => super::read_json(path)?,
        None => SimConfig::default(),
    };
    if args.model.is_some() && !matches!(args.predictor, PredictorChoice::Gru) {
        anyhow::bail!("--model needs --predictor gru");
    }
    let trajectory = run_paper_with_model(config, args.predictor, args.steps, args.model.as_deref())?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let json_path = args.out.join("paper_scenario.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&trajectory)?)?;
    let png_path = args.out.join("paper_scenario.png");
    plot::paper_figure(&trajectory, &png_path)?;

    let speeds: Vec<f64> = trajectory.ev_states.iter().map(|s| s.v).collect();
    let min_speed = speeds.iter().copied().fold(f64::INFINITY, f64::min);
    let tv_final = trajectory.tv_states.last().expect("start state is always present");
    println!("Paper scenario ({} steps of {} s, EV driver {}, TV driver {})", trajectory.len(), trajectory.dt, trajectory.ev_driver, trajectory.tv_driver);
    println!("  collision:              {}", trajectory.collision);
    println!("  min ellipse value:      {:.3}", trajectory.min_ellipse_value);
    println!("  min rectangle distance: {:.3} m", trajectory.min_rectangle_distance);
    println!("  EV speed: start {:.2}, min {:.2}, end {:.2} m/s", speeds[0], min_speed, speeds[speeds.len() - 1]);
    println!("  TV final lateral position: {:.3} m (middle lane centre 7.875)", tv_final.y);
    println!("  wrote {} and {}", json_path.display(), png_path.display());
    Ok(())
}
