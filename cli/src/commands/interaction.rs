//! `lanechange interaction`: every EV driver, with each hedge of its safety constraint, against every TV
//! driver on the same seeded episodes: safety next to efficiency (docs/interaction.md).

use clap::{Args, ValueEnum};
use controller::{OnsetHedge, PredictionMargin};
use env::evaluation::{
    aligned_table, csv_table, fixed_or_dash, markdown_table, DriverSummary, Evaluation, SummaryJson,
};
use env::{DriverKind, DriverName, DriverRegistry, MpcConfig, SimConfig};
use serde::Serialize;

use crate::progress;

/// A hedge of the EV's safety constraint against what its prediction cannot know yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Hedge {
    /// The prediction alone (the paper's constraint).
    None,
    /// The onset hedge: constant velocity as well for 1 s after a manoeuvre begins (the default).
    Onset,
    /// The prediction margin of the `hedged` preset: the ellipse's lateral semi-axis grows with the
    /// prediction time.
    Margin,
    /// Both (the `hedged` preset on top of `defensive`).
    Both,
}

impl Hedge {
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Onset => "onset",
            Self::Margin => "margin",
            Self::Both => "both",
        }
    }

    /// `mpc` with this hedge (and no other).
    pub fn apply(&self, mpc: &mut MpcConfig) {
        let onset = matches!(self, Self::Onset | Self::Both);
        let margin = matches!(self, Self::Margin | Self::Both);
        mpc.safety.onset_hedge = if onset { OnsetHedge::default() } else { OnsetHedge::None };
        mpc.safety.prediction_margin = PredictionMargin {
            longitudinal_m_per_s: 0.0,
            lateral_m_per_s: if margin { MpcConfig::hedged().safety.prediction_margin.lateral_m_per_s } else { 0.0 },
        };
    }
}

#[derive(Args)]
pub struct InteractionArgs {
    /// EV drivers (comma-separated); drivers the hedges do not change (mpc, reactive_mpc, which plans with
    /// `reactive.mpc`) get one row, not one per hedge.
    #[arg(long, value_delimiter = ',', default_value = "gru_mpc,cv_mpc,oracle_mpc,game_mpc,mpc")]
    ev_drivers: Vec<DriverKind>,
    /// Hedges of the EV's safety constraint (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "none,onset,margin,both")]
    hedges: Vec<Hedge>,
    /// TV drivers (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "mpc,reactive_mpc,game_mpc")]
    tv_drivers: Vec<DriverKind>,
    /// MPC preset of the EV drivers, the hedges applied on top.
    #[arg(long, default_value = "defensive", value_parser = clap::builder::PossibleValuesParser::new(MpcConfig::preset_names()))]
    ev_mpc: String,
    /// Every planned cut-in, however close (`scenario.gap_acceptance = null`).
    #[arg(long)]
    every_cut_in: bool,
    /// Episodes, config and output folder (results.md, results.csv, summaries.json); the hedges apply on
    /// top of the preset.
    #[command(flatten)]
    run: super::EpisodeArgs,
}

/// One cell block of the table: an EV driver with a hedge against a TV driver.
struct Row {
    ev_driver: String,
    hedge: &'static str,
    tv_driver: String,
    summary: DriverSummary,
}

/// A row in `summaries.json`: its summary as `lanechange evaluate --json` gives one (every column of the
/// evaluation tables, the per-phase prediction RMSEs included).
#[derive(Serialize)]
struct RowJson<'a> {
    ev_driver: &'a str,
    hedge: &'a str,
    tv_driver: &'a str,
    summary: SummaryJson<'a>,
}

impl<'a> From<&'a Row> for RowJson<'a> {
    fn from(r: &'a Row) -> Self {
        Self { ev_driver: &r.ev_driver, hedge: r.hedge, tv_driver: &r.tv_driver, summary: SummaryJson::of(&r.summary) }
    }
}

/// The columns of the compact table, with how each is read from a row.
type Column = (&'static str, fn(&Row) -> String);

const COLUMNS: [Column; 11] = [
    ("ev driver", |r| r.ev_driver.clone()),
    ("hedge", |r| r.hedge.to_owned()),
    ("tv driver", |r| r.tv_driver.clone()),
    ("collisions %", |r| fixed_or_dash(100.0 * r.summary.collision_rate, 1)),
    ("off-road %", |r| fixed_or_dash(100.0 * r.summary.off_road_rate, 1)),
    ("min ellipse", |r| fixed_or_dash(r.summary.worst_min_ellipse_value, 3)),
    ("speed m/s", |r| fixed_or_dash(r.summary.mean_speed_m_s, 3)),
    ("lost s", |r| fixed_or_dash(r.summary.mean_time_lost_s, 3)),
    ("jerk", |r| fixed_or_dash(r.summary.mean_abs_jerk, 3)),
    ("cut-ins %", |r| fixed_or_dash(100.0 * r.summary.cut_in_completion_rate, 1)),
    ("game %", |r| fixed_or_dash(100.0 * r.summary.game_converged_rate, 1)),
];

/// Each row's cells in [`COLUMNS`] order.
fn cells(rows: &[Row]) -> Vec<Vec<String>> {
    rows.iter().map(|r| COLUMNS.iter().map(|c| c.1(r)).collect()).collect()
}

/// Aligned columns for a terminal (under 120 characters for the built-in driver names).
fn terminal(rows: &[Row]) -> String {
    aligned_table(&COLUMNS.map(|c| c.0), &cells(rows), 3, " ")
}

pub fn run(args: InteractionArgs) -> anyhow::Result<()> {
    let mut base = args.run.sim_config()?;
    super::apply_ev_preset(&mut base, &args.ev_mpc)?;
    if args.every_cut_in {
        base.scenario.gap_acceptance = None;
    }
    base.validate()?;
    super::check_drivers("--ev-drivers", &args.ev_drivers)?;
    super::check_drivers("--tv-drivers", &args.tv_drivers)?;
    super::note_unhedged_ev_drivers(&args.ev_drivers);
    let hedges: Vec<&str> = args.hedges.iter().map(Hedge::as_str).collect();
    super::check_distinct("--hedges", &hedges)?;
    let mut jobs: Vec<(DriverKind, Option<Hedge>, DriverKind)> = Vec::new();
    for &tv in &args.tv_drivers {
        for &ev in &args.ev_drivers {
            if ev.reads_safety_hedges() {
                jobs.extend(args.hedges.iter().map(|&h| (ev, Some(h), tv)));
            } else {
                jobs.push((ev, None, tv));
            }
        }
    }
    let seeds = args.run.seeds()?;
    let registry = DriverRegistry::new();
    let configs: Vec<SimConfig> = jobs
        .iter()
        .map(|(_, hedge, _)| {
            let mut config = base.clone();
            if let Some(h) = hedge {
                h.apply(&mut config.ev_mpc);
            }
            config
        })
        .collect();
    let names: Vec<(DriverName, DriverName)> = jobs.iter().map(|&(ev, _, tv)| (ev.into(), tv.into())).collect();
    let evaluations: Vec<Evaluation<'_>> = configs
        .iter()
        .zip(&names)
        .map(|(config, (ev, tv))| Evaluation {
            config,
            ev,
            tv,
            registry: &registry,
            seeds: &seeds,
            steps: args.run.steps,
            include_paper: true,
        })
        .collect();
    // Every evaluation is checked (a pair that cannot face each other: two oracles) before any runs.
    for evaluation in &evaluations {
        evaluation
            .check()
            .map_err(|e| anyhow::anyhow!("--ev-drivers {} with --tv-drivers {}: {e}", evaluation.ev, evaluation.tv))?;
    }
    args.run.create_out()?;
    let bar = progress::bar((seeds.len() as u64 + 1) * jobs.len() as u64, "episodes");
    let mut rows = Vec::with_capacity(jobs.len());
    for (&(ev, hedge, tv), evaluation) in jobs.iter().zip(&evaluations) {
        bar.set_message(format!("{ev} ({}) vs {tv}", hedge.map_or("-", |h| h.as_str())));
        let episodes = evaluation.run(|| bar.inc(1))?;
        rows.push(Row {
            ev_driver: ev.to_string(),
            hedge: hedge.map_or("-", |h| h.as_str()),
            tv_driver: tv.to_string(),
            summary: DriverSummary::from_episodes(ev.as_str(), &episodes),
        });
    }
    bar.finish_and_clear();
    println!(
        "{} seeded episodes (seeds {}) + the paper scenario, {} planned cut-ins, EV MPC preset {}:\n",
        args.run.episodes,
        super::seed_span(&seeds),
        if args.every_cut_in { "every" } else { "gap-accepted" },
        args.ev_mpc
    );
    print!("{}", terminal(&rows));
    println!("(min ellipse: the worst episode's; lost s: time lost against the reference speed; jerk: mean |da/dt|,");
    println!(" m/s^3; cut-ins %: acceptable TV cut-ins completed; game %: best-response steps converged)");
    if let Some(out) = &args.run.out {
        let header = COLUMNS.map(|c| c.0);
        std::fs::write(out.join("results.md"), markdown_table(&header, cells(&rows)))?;
        std::fs::write(out.join("results.csv"), csv_table(&header, cells(&rows)))?;
        let json: Vec<RowJson> = rows.iter().map(RowJson::from).collect();
        std::fs::write(out.join("summaries.json"), serde_json::to_string_pretty(&json)?)?;
        eprintln!("wrote {}/results.md, results.csv, summaries.json", out.display());
    }
    Ok(())
}
