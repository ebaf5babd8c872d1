//! Runs a pair of drivers over seeded episodes in parallel and measures each.

use super::EpisodeMetrics;

/// Most seeded episodes of one evaluation: every episode's metrics (with its solve times) are kept for
/// the tables and plots.
pub const MAX_EPISODES: usize = 100_000;

/// Refuses a driver an evaluation cannot run (`field` names its role): one `registry` does not know, or
/// `external`, which has no actions of its own (it stands for an agent).
pub fn check_evaluated_driver(
    field: &str,
    name: &crate::DriverName,
    registry: &crate::DriverRegistry,
) -> Result<(), crate::EnvError> {
    registry.check(field, name)?;
    if name.is(crate::DriverKind::External) {
        return Err(crate::EnvError::config(field, "`external` has no actions of its own (it stands for an agent)"));
    }
    Ok(())
}

/// Rolls out `ev` against `tv` over the seeded randomised scenarios `seeds` (and the paper scenario first,
/// when `include_paper`), `steps` control periods each, in parallel; `on_episode` is called after each.
/// At most [`MAX_EPISODES`] seeds and [`MAX_EPISODE_STEPS`](crate::agent::MAX_EPISODE_STEPS) steps; the
/// drivers and counts are checked before any episode runs, so a call without episodes checks them alone.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_episodes(
    config: &crate::SimConfig,
    ev: &crate::DriverName,
    tv: &crate::DriverName,
    registry: &crate::DriverRegistry,
    seeds: &[u64],
    steps: usize,
    include_paper: bool,
    on_episode: impl Fn() + Sync,
) -> Result<Vec<EpisodeMetrics>, crate::EnvError> {
    use rayon::prelude::*;
    if seeds.len() > MAX_EPISODES {
        return Err(crate::EnvError::config(
            "episodes",
            format!("must be at most {MAX_EPISODES}, got {}", seeds.len()),
        ));
    }
    if steps == 0 || steps > crate::agent::MAX_EPISODE_STEPS {
        return Err(crate::EnvError::config(
            "steps",
            format!("must be in 1..={}, got {steps}", crate::agent::MAX_EPISODE_STEPS),
        ));
    }
    check_evaluated_driver("ev_driver", ev, registry)?;
    check_evaluated_driver("tv_driver", tv, registry)?;
    let run = |scenario: Option<u64>| -> Result<EpisodeMetrics, crate::EnvError> {
        let mut sim = crate::Simulation::with_named_drivers(config.clone(), ev, tv, registry)?;
        let episode = |sim: &mut crate::Simulation| -> Result<EpisodeMetrics, crate::EnvError> {
            match scenario {
                Some(seed) => sim.reset(Some(seed))?,
                None => sim.reset_to(crate::Scenario::paper())?,
            };
            Ok(EpisodeMetrics::from_trajectory(&crate::rollout(sim, steps)?))
        };
        let metrics = episode(&mut sim).map_err(|e| {
            e.noting(&match scenario {
                Some(seed) => format!("in the episode of seed {seed}"),
                None => "in the paper scenario".to_owned(),
            })
        })?;
        on_episode();
        Ok(metrics)
    };
    let jobs: Vec<Option<u64>> =
        include_paper.then_some(None).into_iter().chain(seeds.iter().map(|&s| Some(s))).collect();
    jobs.into_par_iter().map(run).collect()
}
