//! `lanechange evaluate`: every EV driver over the same seeded episodes in parallel, the metrics table and its files.

use clap::Args;
use env::evaluation::{
    summaries_csv, summaries_markdown, summaries_terminal, DriverSummary, EpisodeMetrics, Evaluation,
};
use env::{DriverKind, DriverRegistry};

use crate::{plot, progress};

#[derive(Args)]
pub struct EvaluateArgs {
    /// EV drivers to compare (comma-separated): mpc (no safety constraint), gru_mpc, cv_mpc, oracle_mpc,
    /// game_mpc, reactive_mpc, scripted, constant_speed.
    #[arg(long, value_delimiter = ',', default_values_t = env::evaluation::BASELINE_EV_DRIVERS)]
    drivers: Vec<DriverKind>,
    /// TV driver (also `--tv-driver`, the Python evaluation's name for it).
    #[arg(long, visible_alias = "tv-driver", default_value = "mpc")]
    tv: DriverKind,
    /// Leave the paper scenario out.
    #[arg(long)]
    no_paper: bool,
    /// Episodes, config and output folder (results.csv, results.md, min_distance_cdf.png,
    /// min_ellipse_cdf.png).
    #[command(flatten)]
    run: super::EpisodeArgs,
    #[command(flatten)]
    ev: super::EvMpcArgs,
    /// Print the summaries as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvaluateArgs) -> anyhow::Result<()> {
    let mut config = args.run.sim_config()?;
    args.ev.apply(&mut config)?;
    config.validate()?;
    super::check_drivers("--drivers", &args.drivers)?;
    super::check_drivers("--tv", &[args.tv])?;
    if args.ev.ev_mpc.is_some() || args.ev.no_onset_hedge {
        super::note_unhedged_ev_drivers(&args.drivers);
    }
    let seeds = args.run.seeds()?;
    let (registry, tv) = (DriverRegistry::new(), args.tv.into());
    let names: Vec<env::DriverName> = args.drivers.iter().map(|&d| d.into()).collect();
    let evaluations: Vec<Evaluation<'_>> = names
        .iter()
        .map(|ev| Evaluation {
            config: &config,
            ev,
            tv: &tv,
            registry: &registry,
            seeds: &seeds,
            steps: args.run.steps,
            include_paper: !args.no_paper,
        })
        .collect();
    // Every evaluation is checked (a pair that cannot face each other: two oracles) before any runs.
    for evaluation in &evaluations {
        evaluation.check().map_err(|e| anyhow::anyhow!("--drivers {} with --tv {}: {e}", evaluation.ev, args.tv))?;
    }
    args.run.create_out()?;
    let per_driver = seeds.len() as u64 + u64::from(!args.no_paper);
    let bar = progress::bar(per_driver * args.drivers.len() as u64, "episodes");
    let mut results: Vec<(String, Vec<EpisodeMetrics>)> = Vec::new();
    for evaluation in &evaluations {
        bar.set_message(evaluation.ev.to_string());
        results.push((evaluation.ev.to_string(), evaluation.run(|| bar.inc(1))?));
    }
    bar.finish_and_clear();
    let summaries: Vec<DriverSummary> = results.iter().map(|(d, e)| DriverSummary::from_episodes(d, e)).collect();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&env::evaluation::summaries_json(&summaries))?);
    } else {
        println!(
            "{} seeded episodes (seeds {}){} of {} steps, EV MPC preset {}, TV driver {}:\n",
            args.run.episodes,
            super::seed_span(&seeds),
            if args.no_paper { "" } else { " + the paper scenario" },
            args.run.steps,
            args.ev.ev_mpc.as_deref().unwrap_or(if args.run.config.is_some() { "from --config" } else { "paper" }),
            args.tv
        );
        print!("{}", summaries_terminal(&summaries));
        println!("(key columns; every column in --out DIR/results.md and results.csv, or with --json)");
    }
    if let Some(out) = &args.run.out {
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
