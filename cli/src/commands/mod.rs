//! The subcommands of `lanechange`, one module each, and the JSON reading they share.

pub mod bench;
pub mod dataset;
pub mod evaluate;
pub mod interaction;
pub mod mpc;
pub mod paper;
pub mod predict;
pub mod train_predictor;

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

/// The largest JSON input file read: far above any config, problem or history, and a bound on the memory
/// a mistaken path (`/dev/zero`, a data set) can take.
const MAX_JSON_BYTES: u64 = 64 << 20;

/// Reads and parses a JSON file holding one object (every input of the CLI is one), naming the file and
/// the path of the offending field on failure.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    use std::io::Read;
    let cannot_read = || format!("cannot read {}", path.display());
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|file| file.take(MAX_JSON_BYTES + 1).read_to_string(&mut text))
        .with_context(cannot_read)?;
    if text.len() as u64 > MAX_JSON_BYTES {
        anyhow::bail!("{} is larger than {} MiB, the most a JSON input may be", path.display(), MAX_JSON_BYTES >> 20);
    }
    // serde reads a struct from an array too, field by field in order: a JSON input is an object.
    if !text.trim_start().starts_with('{') {
        anyhow::bail!("invalid JSON in {}: expected an object {{...}}", path.display());
    }
    let mut de = serde_json::Deserializer::from_str(&text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let at = e.path().to_string();
        // "." is the whole input, "?" a position the parser did not reach (a truncated file).
        let where_ = if at == "." || at == "?" { String::new() } else { format!(" at `{at}`") };
        anyhow::anyhow!(
            "invalid JSON in {}{where_}: {}",
            path.display(),
            env::plain_parse_error(&e.inner().to_string())
        )
    })?;
    de.end().map_err(|e| anyhow::anyhow!("invalid JSON in {}: text after its object ({e})", path.display()))?;
    Ok(value)
}

/// The EV MPC options shared by `paper` and `evaluate`.
#[derive(Args)]
pub struct EvMpcArgs {
    /// MPC preset of the EV drivers (paper, comfort, defensive, hedged), replacing the config's `ev_mpc` except
    /// its `solver` block (which QP backend and its settings: independent of the preset).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(env::MpcConfig::preset_names()))]
    pub ev_mpc: Option<String>,
    /// The paper's safety constraint: the EV drivers use their prediction alone, without the default
    /// onset hedge (`ev_mpc.safety.onset_hedge = "none"`).
    #[arg(long)]
    pub no_onset_hedge: bool,
}

/// The episodes an evaluation runs and where it writes, shared by `lanechange evaluate` and `interaction`.
#[derive(Args)]
pub struct EpisodeArgs {
    /// Number of seeded randomised episodes (seeds seed, seed + 1, ...), plus the paper scenario; at most
    /// 100,000 (every episode's record is kept for the tables and plots).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(0..=MAX_EPISODES))]
    pub episodes: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Control periods per episode (50 = 10 s), at most 100,000.
    #[arg(long, default_value_t = env::agent::DEFAULT_EPISODE_STEPS, value_parser = episode_steps())]
    pub steps: usize,
    /// Optional SimConfig JSON (an `--ev-mpc` preset replaces its `ev_mpc` except the solver block).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder for the tables (and plots, for `evaluate`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl EpisodeArgs {
    /// The config of `--config`, or the default.
    pub fn sim_config(&self) -> anyhow::Result<env::SimConfig> {
        match &self.config {
            Some(path) => read_json(path),
            None => Ok(env::SimConfig::default()),
        }
    }

    /// The seeds `seed..seed + episodes`, or an error if they would run past the last `u64`.
    pub fn seeds(&self) -> anyhow::Result<Vec<u64>> {
        seed_range(self.seed, self.episodes)
    }

    /// Creates the output folder before any episode runs, so that a folder that cannot be written costs
    /// nothing.
    pub fn create_out(&self) -> anyhow::Result<()> {
        match &self.out {
            Some(out) => std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display())),
            None => Ok(()),
        }
    }
}

/// Most seeded episodes of one `evaluate` or `interaction` run (the evaluation's own bound).
pub const MAX_EPISODES: u64 = env::evaluation::MAX_EPISODES as u64;

/// The parser of a count of control periods: 1 ..= the environment's episode limit.
pub fn episode_steps() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..=env::agent::MAX_EPISODE_STEPS as u64)
}

/// The seeds of `seeds` (consecutive) as a header shows them: `first..=last`, or `none`.
pub fn seed_span(seeds: &[u64]) -> String {
    match (seeds.first(), seeds.last()) {
        (Some(first), Some(last)) => format!("{first}..={last}"),
        _ => "none".to_owned(),
    }
}

/// The `count` seeds from `first` on, or an error naming `--seed` if the last does not fit a `u64`.
pub fn seed_range(first: u64, count: u64) -> anyhow::Result<Vec<u64>> {
    match first.checked_add(count.saturating_sub(1)) {
        Some(_) => Ok((0..count).map(|i| first + i).collect()),
        None => anyhow::bail!("--seed {first} with {count} episodes runs past the last seed, {}", u64::MAX),
    }
}

/// Refuses a driver list (`flag`) with a driver the evaluation cannot run
/// ([`env::evaluation::check_evaluated_driver`]) or one listed twice, before any of them runs.
pub fn check_drivers(flag: &str, drivers: &[env::DriverKind]) -> anyhow::Result<()> {
    let registry = env::DriverRegistry::new();
    for &driver in drivers {
        env::evaluation::check_evaluated_driver(flag, &driver.into(), &registry).map_err(|e| match e {
            env::EnvError::Config { reason, .. } => anyhow::anyhow!("{flag}: {reason}"),
            other => other.into(),
        })?;
    }
    check_distinct(flag, drivers)
}

/// Refuses a list (`flag`) that names a value twice: its rows would repeat.
pub fn check_distinct<T: PartialEq + std::fmt::Display>(flag: &str, values: &[T]) -> anyhow::Result<()> {
    match values.iter().enumerate().find(|(i, v)| values[..*i].contains(v)) {
        Some((_, v)) => anyhow::bail!("{flag}: `{v}` is listed twice"),
        None => Ok(()),
    }
}

/// `config`'s EV MPC replaced by the preset `--ev-mpc` names, except its solver block: a preset is a
/// controller, the solver settings stay the config's.
pub fn apply_ev_preset(config: &mut env::SimConfig, preset: &str) -> anyhow::Result<()> {
    let solver = config.ev_mpc.solver.clone();
    config.ev_mpc = env::MpcConfig::preset(preset).map_err(|e| anyhow::anyhow!("--ev-mpc: {}", e.reason))?;
    config.ev_mpc.solver = solver;
    Ok(())
}

/// Says on stderr that the EV MPC preset and hedges leave a `reactive_mpc` EV among `drivers` as it is
/// (it plans with `reactive.mpc`), so that its rows are not read as the preset's.
pub fn note_unhedged_ev_drivers(drivers: &[env::DriverKind]) {
    if drivers.contains(&env::DriverKind::ReactiveMpc) {
        eprintln!(
            "note: reactive_mpc plans with its own MPC config `reactive.mpc` (default \"defensive\"): \
             the EV MPC preset and hedges do not change it"
        );
    }
}

impl EvMpcArgs {
    /// `config` with these options applied (the preset first, then the hedge).
    pub fn apply(&self, config: &mut env::SimConfig) -> anyhow::Result<()> {
        if let Some(preset) = &self.ev_mpc {
            apply_ev_preset(config, preset)?;
        }
        if self.no_onset_hedge {
            config.ev_mpc.safety.onset_hedge = controller::OnsetHedge::None;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::EvMpcArgs;

    #[test]
    fn an_ev_mpc_preset_keeps_the_configs_solver_block() {
        let mut config = env::SimConfig::default();
        config.ev_mpc.solver.backend = controller::QpBackendKind::Clarabel;
        config.ev_mpc.solver.condensed.max_dual_iterations = 3;
        config.ev_mpc.horizon = 12;
        EvMpcArgs { ev_mpc: Some("defensive".to_owned()), no_onset_hedge: true }.apply(&mut config).unwrap();
        let mut expected = env::MpcConfig::defensive();
        expected.solver.backend = controller::QpBackendKind::Clarabel;
        expected.solver.condensed.max_dual_iterations = 3;
        expected.safety.onset_hedge = controller::OnsetHedge::None;
        assert_eq!(config.ev_mpc, expected);
    }
}
