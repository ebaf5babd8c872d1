//! Runs a pair of drivers over seeded episodes and measures each: in parallel, or in lockstep with one
//! batched prediction call per control period.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use predictor::PredictionRequest;

use super::EpisodeMetrics;
use crate::Role;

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

/// An evaluation: `ev` against `tv` over the seeded randomised scenarios `seeds` (and the paper scenario
/// first, when `include_paper`), `steps` control periods each. At most [`MAX_EPISODES`] seeds and
/// [`MAX_EPISODE_STEPS`](crate::agent::MAX_EPISODE_STEPS) steps; the drivers and counts are checked before
/// any episode runs, so a run without episodes checks them alone.
#[derive(Clone, Copy)]
pub struct Evaluation<'a> {
    pub config: &'a crate::SimConfig,
    pub ev: &'a crate::DriverName,
    pub tv: &'a crate::DriverName,
    /// Where the names that are not built in are registered.
    pub registry: &'a crate::DriverRegistry,
    pub seeds: &'a [u64],
    pub steps: usize,
    pub include_paper: bool,
}

/// Answers one step's prediction requests of the evaluated EV driver across episodes, a row per request
/// (a batched predictor's one call).
pub type BatchAnswer<'f> = dyn FnMut(&[PredictionRequest<'_>]) -> Result<Vec<Vec<[f64; 2]>>, crate::EnvError> + 'f;

/// Episodes run side by side by [`Evaluation::run_in_lockstep`]: bounds the simulations alive at once.
const LOCKSTEP_EPISODES: usize = 1024;

/// The fewest episodes an evaluation splits over the thread pool (one runs on the calling thread).
const POOL_MIN_EPISODES: usize = 2;

impl Evaluation<'_> {
    /// What [`run`](Self::run) checks before any episode (counts, drivers, their pairing): a caller with
    /// several evaluations checks them all first, so that a bad last one does not discard the others' work.
    pub fn check(&self) -> Result<(), crate::EnvError> {
        self.checked_jobs().map(|_| ())
    }

    /// Each episode's metrics, the episodes run in parallel; `on_episode` is called after each. An error is
    /// the one of the first failing episode in the order of the seeds (the paper scenario first), whichever
    /// thread met it first, so a run reports the same error every time: the episodes after a failing one
    /// stop, those before it run to their end (one of them may fail too).
    pub fn run(&self, on_episode: impl Fn() + Sync) -> Result<Vec<EpisodeMetrics>, crate::EnvError> {
        self.run_until(&AtomicBool::new(false), on_episode)
    }

    /// [`run`](Self::run), stopped within a control period of every episode under way once `stop` is set
    /// (from another thread: a caller watching for an interrupt), with an [`EnvError::State`](crate::EnvError)
    /// saying so.
    pub fn run_until(
        &self,
        stop: &AtomicBool,
        on_episode: impl Fn() + Sync,
    ) -> Result<Vec<EpisodeMetrics>, crate::EnvError> {
        use rayon::prelude::*;
        let jobs = self.checked_jobs()?;
        crate::threads::ensure_pool_for(jobs.len(), POOL_MIN_EPISODES)?;
        // The lowest index of a failed episode: the episodes after it stop, as they cannot change the
        // error reported; those before it run on, and one of them may fail first in seed order.
        let first_failure = AtomicUsize::new(usize::MAX);
        let run = |(i, job): (usize, Episode)| -> Option<Result<EpisodeMetrics, crate::EnvError>> {
            let stopped = || stop.load(Ordering::Relaxed) || i > first_failure.load(Ordering::Relaxed);
            if stopped() {
                return None;
            }
            let episode = || -> Result<Option<crate::Trajectory>, crate::EnvError> {
                let mut sim = self.simulation()?;
                job.start(&mut sim)?;
                crate::rollout_until(&mut sim, self.steps, stopped)
            };
            let result = match episode() {
                Ok(None) => return None,
                Ok(Some(trajectory)) => Ok(EpisodeMetrics::from_trajectory(&trajectory)),
                Err(e) => {
                    first_failure.fetch_min(i, Ordering::Relaxed);
                    Err(job.note(e))
                }
            };
            on_episode();
            Some(result)
        };
        let outcomes: Vec<_> = jobs.into_par_iter().enumerate().map(run).collect();
        if stop.load(Ordering::Relaxed) {
            return Err(crate::EnvError::State("the evaluation was stopped".to_owned()));
        }
        // Every episode before the first failure ran to its end, so the first `None` comes after an error.
        outcomes.into_iter().map_while(|outcome| outcome).collect()
    }

    /// [`run`](Self::run) with the EV driver's predictions answered by `answer`, once per control period
    /// for all the episodes under way ([`crate::Driver::supply_prediction`]), which then step in parallel:
    /// for a predictor that is cheapest asked for many requests at once. The episodes are the ones
    /// [`run`](Self::run) gives when `answer`'s rows are what the driver's predictor would return.
    pub fn run_in_lockstep(&self, answer: &mut BatchAnswer<'_>) -> Result<Vec<EpisodeMetrics>, crate::EnvError> {
        use rayon::prelude::*;
        let jobs = self.checked_jobs()?;
        crate::threads::ensure_pool_for(jobs.len(), POOL_MIN_EPISODES)?;
        let mut metrics = Vec::with_capacity(jobs.len());
        for chunk in jobs.chunks(LOCKSTEP_EPISODES) {
            let mut runs = chunk
                .iter()
                .map(|&job| {
                    let mut sim = self.simulation()?;
                    job.start(&mut sim)
                        .and_then(|()| crate::Trajectory::start(&sim))
                        .map_err(|e| job.note(e))
                        .map(|trajectory| LockstepRun { job, sim, trajectory, done: false })
                })
                .collect::<Result<Vec<_>, _>>()?;
            for step in 0..self.steps {
                let (asking, answers) = {
                    let (asking, requests): (Vec<usize>, Vec<PredictionRequest<'_>>) = runs
                        .iter()
                        .enumerate()
                        .filter(|(_, r)| !r.done)
                        .filter_map(|(i, r)| Some((i, r.sim.prediction_request(Role::Ev)?)))
                        .unzip();
                    if requests.is_empty() {
                        (asking, Vec::new())
                    } else {
                        let answers = answer(&requests).map_err(|e| {
                            e.noting(&Episode::describe_requests(asking.iter().map(|&i| runs[i].job), step))
                        })?;
                        (asking, answers)
                    }
                };
                if answers.len() != asking.len() {
                    return Err(crate::EnvError::State(format!(
                        "{} answers to {} prediction requests",
                        answers.len(),
                        asking.len()
                    )));
                }
                for (i, positions) in asking.into_iter().zip(answers) {
                    runs[i].sim.supply_prediction(Role::Ev, positions).map_err(|e| runs[i].job.note(e))?;
                }
                // Every episode takes the step, and the error reported is the first in seed order.
                let stepped: Vec<Result<(), crate::EnvError>> = runs
                    .par_iter_mut()
                    .filter(|r| !r.done)
                    .map(|r| {
                        let record = r.sim.step(None, None).map_err(|e| r.job.note(e))?;
                        r.done = record.terminated;
                        r.trajectory.push(record);
                        Ok(())
                    })
                    .collect();
                stepped.into_iter().collect::<Result<(), _>>()?;
                if runs.iter().all(|r| r.done) {
                    break;
                }
            }
            metrics.extend(runs.iter().map(|r| EpisodeMetrics::from_trajectory(&r.trajectory)));
        }
        Ok(metrics)
    }

    fn simulation(&self) -> Result<crate::Simulation, crate::EnvError> {
        crate::Simulation::with_named_drivers(self.config.clone(), self.ev, self.tv, self.registry)
    }

    /// The episodes (the paper scenario first, when asked for), after checking the counts and drivers.
    fn checked_jobs(&self) -> Result<Vec<Episode>, crate::EnvError> {
        if self.seeds.len() > MAX_EPISODES {
            return Err(crate::EnvError::config(
                "episodes",
                format!("must be at most {MAX_EPISODES}, got {}", self.seeds.len()),
            ));
        }
        if self.steps == 0 || self.steps > crate::agent::MAX_EPISODE_STEPS {
            return Err(crate::EnvError::config(
                "steps",
                format!("must be in 1..={}, got {}", crate::agent::MAX_EPISODE_STEPS, self.steps),
            ));
        }
        check_evaluated_driver("ev_driver", self.ev, self.registry)?;
        check_evaluated_driver("tv_driver", self.tv, self.registry)?;
        // The pairing: two drivers that cannot face each other (two oracles) are refused here, not in the
        // first episode.
        self.simulation()?;
        let seeded = self.seeds.iter().map(|&s| Episode::Seeded(s));
        Ok(self.include_paper.then_some(Episode::Paper).into_iter().chain(seeded).collect())
    }
}

/// One episode of a lockstep evaluation, under way.
struct LockstepRun {
    job: Episode,
    sim: crate::Simulation,
    trajectory: crate::Trajectory,
    done: bool,
}

/// An evaluation's episode: a seeded randomised scenario, or the paper's.
#[derive(Debug, Clone, Copy)]
enum Episode {
    Seeded(u64),
    Paper,
}

impl Episode {
    fn start(self, sim: &mut crate::Simulation) -> Result<(), crate::EnvError> {
        match self {
            Self::Seeded(seed) => sim.reset(Some(seed)).map(|_| ()),
            Self::Paper => sim.reset_to(crate::Scenario::paper()).map(|_| ()),
        }
    }

    /// Which episodes a lockstep batch's requests came from, in request order, at control step `step`
    /// (consecutive seeds as ranges): a batch answer's error names a request by its index.
    fn describe_requests(episodes: impl Iterator<Item = Self>, step: usize) -> String {
        let mut parts: Vec<String> = Vec::new();
        let mut run: Option<(u64, u64)> = None;
        let close = |run: &mut Option<(u64, u64)>, parts: &mut Vec<String>| {
            if let Some((first, last)) = run.take() {
                parts.push(if first == last { format!("seed {first}") } else { format!("seeds {first}-{last}") });
            }
        };
        for episode in episodes {
            match (episode, run) {
                (Self::Seeded(seed), Some((first, last))) if last.checked_add(1) == Some(seed) => {
                    run = Some((first, seed))
                }
                (Self::Seeded(seed), _) => {
                    close(&mut run, &mut parts);
                    run = Some((seed, seed));
                }
                (Self::Paper, _) => {
                    close(&mut run, &mut parts);
                    parts.push("the paper scenario".to_owned());
                }
            }
        }
        close(&mut run, &mut parts);
        format!("at control step {step}, the requests in order from: {}", parts.join(", "))
    }

    /// `e` saying in which episode it happened.
    fn note(self, e: crate::EnvError) -> crate::EnvError {
        e.noting(&match self {
            Self::Seeded(seed) => format!("in the episode of seed {seed}"),
            Self::Paper => "in the paper scenario".to_owned(),
        })
    }
}
