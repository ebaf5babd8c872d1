//! `lanechange evaluate`: every EV driver over the same seeded episodes in parallel, the metrics table and its files.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use env::evaluation::{
    evaluate_episodes, summaries_csv, summaries_markdown, summaries_terminal, DriverSummary, EpisodeMetrics,
};
use env::{DriverKind, DriverRegistry, SimConfig};

use crate::{plot, progress};

#[derive(Args)]
pub struct EvaluateArgs {
    /// EV drivers to compare (comma-separated): mpc (no safety constraint), gru_mpc, cv_mpc, oracle_mpc,
    /// scripted, constant_speed.
    #[arg(long, value_delimiter = ',', default_value = "gru_mpc,cv_mpc,oracle_mpc,mpc")]
    drivers: Vec<DriverKind>,
    /// TV driver.
    #[arg(long, default_value = "mpc")]
    tv: DriverKind,
    /// Number of seeded randomised episodes (seeds seed, seed + 1, ...), plus the paper scenario.
    #[arg(long, default_value_t = 100)]
    episodes: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Control periods per episode (50 = 10 s).
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Leave the paper scenario out.
    #[arg(long)]
    no_paper: bool,
    /// Output folder: results.csv, results.md, min_distance_cdf.png, min_ellipse_cdf.png.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Optional SimConfig JSON.
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    ev: super::EvMpcArgs,
    /// Print the summaries as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvaluateArgs) -> anyhow::Result<()> {
    let mut config: SimConfig = match &args.config {
        Some(path) => super::read_json(path)?,
        None => SimConfig::default(),
    };
    args.ev.apply(&mut config)?;
    config.validate()?;
    let seeds: Vec<u64> = (0..args.episodes).map(|i| args.seed + i).collect();
    let per_driver = seeds.len() as u64 + u64::from(!args.no_paper);
    let bar = progress::bar(per_driver * args.drivers.len() as u64, "episodes");
    let mut results: Vec<(String, Vec<EpisodeMetrics>)> = Vec::new();
    for &driver in &args.drivers {
        bar.set_message(driver.to_string());
        let episodes = evaluate_episodes(
            &config,
            &driver.into(),
            &args.tv.into(),
            &DriverRegistry::new(),
            &seeds,
            args.steps,
            !args.no_paper,
            || bar.inc(1),
        )?;
        results.push((driver.to_string(), episodes));
    }
    bar.finish_and_clear();
    let summaries: Vec<DriverSummary> = results.iter().map(|(d, e)| DriverSummary::from_episodes(d, e)).collect();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summaries)?);
    } else {
        println!(
            "{} seeded episodes (seeds {}..{}){} of {} steps, EV MPC preset {}, TV driver {}:\n",
            args.episodes,
            args.seed,
            args.seed + args.episodes,
            if args.no_paper { "" } else { " + the paper scenario" },
            args.steps,
            args.ev.ev_mpc.as_deref().unwrap_or(if args.config.is_some() { "from --config" } else { "paper" }),
            args.tv
        );
        print!("{}", summaries_terminal(&summaries));
        println!("(key columns; every column in --out DIR/results.md and results.csv, or with --json)");
    }
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        std::fs::write(out.join("results.csv"), summaries_csv(&summaries))?;
        std::fs::write(out.join("results.md"), summaries_markdown(&summaries))?;
        std::fs::write(out.join("episodes.json"), serde_json::to_string(&results)?)?;
        let series = |f: fn(&EpisodeMetrics) -> f64| -> Vec<(String, Vec<f64>)> {
            results.iter().map(|(d, e)| (d.clone(), e.iter().map(f).collect())).collect()
        };
        plot::empirical_cdf(
            &series(|e| e.min_distance_m),
            "minimum footprint distance per episode [m]",
            &out.join("min_distance_cdf.png"),
        )?;
        plot::empirical_cdf(
            &series(|e| e.min_ellipse_value),
            "minimum ellipse value per episode",
            &out.join("min_ellipse_cdf.png"),
        )?;
        eprintln!(
            "wrote {}/results.csv, results.md, episodes.json, min_distance_cdf.png, min_ellipse_cdf.png",
            out.display()
        );
    }
    Ok(())
}
