//! Many single-agent environments stepped together in Rust threads, with Gymnasium's or SB3's autoreset, and their snapshots.

use predictor::PredictionRequest;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::config::AgentEnvConfig;
use super::environment::{AgentEnv, AgentEnvSnapshot, OneStep, StepInfo};
use super::snapshot_bytes::{decode, encode, SnapshotKind};
use crate::drivers::DriverRegistry;
use crate::error::EnvError;

/// Most sub-environments of one batch (each holds two drivers and their QP workspaces, ~10 KB, plus its
/// observation buffers): bounds the memory a single constructor call can take.
pub const MAX_NUM_ENVS: usize = 16_384;

/// Sub-environments stepped by one rayon task: a step costs about what waking a thread does, so small
/// batches run on the calling thread (docs/benchmarks.md); one of fewer than two tasks' worth
/// ([`crate::threads::POOL_MIN_ENVS`]) never reaches the pool.
const ENVS_PER_TASK: usize = crate::threads::POOL_MIN_ENVS / 2;

/// [`crate::threads::check_pool_for`] before a batch of `num_envs` runs its parallel iterators.
fn ensure_pool_for(num_envs: usize) -> Result<(), EnvError> {
    crate::threads::ensure_pool_for(num_envs, crate::threads::POOL_MIN_ENVS)
}

/// When a finished sub-environment is reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoresetMode {
    /// Gymnasium >= 1.0: the step after the last one resets (its action is ignored, reward 0).
    NextStep,
    /// stable-baselines3: the last step already returns the new episode's first observation and keeps
    /// the last one as `final_observation`.
    SameStep,
}

/// One step of every sub-environment (single-agent), flat arrays of `num_envs` entries. The batch keeps
/// it and overwrites it on every step, so that a step allocates nothing once its buffers exist.
#[derive(Debug, Clone)]
pub struct BatchStep {
    /// `num_envs * obs_len`, row per environment.
    pub observations: Vec<f32>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// `num_envs * obs_len`: row `i` is environment `i`'s last observation if its episode ended in this
    /// step ([`AutoresetMode::SameStep`] only; see [`final_observation`](Self::final_observation)).
    final_observations: Vec<f32>,
    has_final_observation: Vec<bool>,
    /// `None` for a sub-environment that was reset in this step ([`AutoresetMode::NextStep`]).
    pub infos: Vec<Option<StepInfo>>,
}

/// Equal content: the final observations are compared where there is one (the other rows of their
/// buffer hold whatever an earlier step left).
impl PartialEq for BatchStep {
    fn eq(&self, other: &Self) -> bool {
        self.observations == other.observations
            && self.rewards == other.rewards
            && self.terminated == other.terminated
            && self.truncated == other.truncated
            && self.infos == other.infos
            && (0..self.rewards.len()).all(|i| self.final_observation(i) == other.final_observation(i))
    }
}

impl BatchStep {
    /// Environment `i`'s last observation of the episode that ended in this step
    /// ([`AutoresetMode::SameStep`], whose `observations` row is then the new episode's first).
    pub fn final_observation(&self, i: usize) -> Option<&[f32]> {
        let len = self.observations.len() / self.rewards.len().max(1);
        self.has_final_observation.get(i)?.then(|| &self.final_observations[i * len..(i + 1) * len])
    }

    /// Buffers for `num_envs` environments of `obs_len` observations (their infos empty).
    fn sized(num_envs: usize, obs_len: usize) -> Self {
        Self {
            observations: vec![0.0; num_envs * obs_len],
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            final_observations: vec![0.0; num_envs * obs_len],
            has_final_observation: vec![false; num_envs],
            infos: vec![None; num_envs],
        }
    }
}

#[derive(Clone)]
struct Slot {
    env: AgentEnv,
    needs_reset: bool,
    /// The info buffers of the step before a reset step (whose info is `None`), for the step after it.
    spare_info: Option<StepInfo>,
}

/// A sub-environment's snapshot and its autoreset bookkeeping (the step count is the environment's own).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlotSnapshot {
    pub env: AgentEnvSnapshot,
    pub needs_reset: bool,
}

/// Everything needed to rebuild a [`BatchAgentEnv`] exactly ([`BatchAgentEnv::snapshot`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSnapshot {
    pub mode: AutoresetMode,
    pub slots: Vec<SlotSnapshot>,
    /// Why the batch refuses to step until a reset (see [`BatchAgentEnv`]'s `failed_step`).
    #[serde(default)]
    pub failed_step: Option<String>,
}

impl BatchSnapshot {
    /// The compact binary form (see `snapshot_bytes`): what pickling uses.
    pub fn to_bytes(&self) -> Result<Vec<u8>, EnvError> {
        encode(SnapshotKind::Batch, self)
    }

    /// A snapshot from [`to_bytes`](Self::to_bytes)'s output; foreign, truncated or tampered bytes are an
    /// error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, EnvError> {
        decode(SnapshotKind::Batch, bytes)
    }
}

/// Many single-agent environments stepped together in Rust threads (a clone copies every one's state).
#[derive(Clone)]
pub struct BatchAgentEnv {
    slots: Vec<Slot>,
    obs_len: usize,
    mode: AutoresetMode,
    /// The latest step, overwritten by the next.
    out: BatchStep,
    /// Why stepping is refused until the next successful reset: no reset yet (a step would start episodes
    /// the caller never saw, all alike), or a step or reset in which some sub-environments failed and the
    /// others went on, so the caller never saw those observations. Clones and snapshots keep it.
    failed_step: Option<String>,
}

/// The registry of environment `i` of `num_envs`: the one shared registry, or the `i`-th of one per
/// environment; any other count is an error.
fn registry_of(registries: &[DriverRegistry], i: usize, num_envs: usize) -> Result<&DriverRegistry, EnvError> {
    match registries.len() {
        1 => Ok(&registries[0]),
        n if n == num_envs => Ok(&registries[i]),
        n => Err(EnvError::config(
            "drivers",
            format!(
                "expected one driver registry shared by every environment or one per environment ({num_envs}), got {n}"
            ),
        )),
    }
}

impl BatchAgentEnv {
    /// `num_envs` environments of `config`, whose drivers may be those of `registries`: one registry
    /// shared by every environment, or one per environment (so that drivers whose predictors keep state
    /// between calls can have their own in each).
    pub fn new(
        config: &AgentEnvConfig,
        num_envs: usize,
        mode: AutoresetMode,
        registries: &[DriverRegistry],
    ) -> Result<Self, EnvError> {
        if num_envs == 0 || num_envs > MAX_NUM_ENVS {
            return Err(EnvError::config("num_envs", format!("must be in 1..={MAX_NUM_ENVS}, got {num_envs}")));
        }
        if config.agents.len() != 1 {
            return Err(EnvError::config("agents", "batched environments control one vehicle each"));
        }
        ensure_pool_for(num_envs)?;
        let slots = (0..num_envs)
            .map(|i| {
                let mut env = AgentEnv::with_registry(config.clone(), registry_of(registries, i, num_envs)?.clone())?;
                env.use_random_stream(i as u64);
                Ok::<_, EnvError>(Slot { env, needs_reset: true, spare_info: None })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self::of_slots(slots, mode))
    }

    /// A batch of `slots` that steps only after a reset (a restored one takes its snapshot's refusal).
    fn of_slots(slots: Vec<Slot>, mode: AutoresetMode) -> Self {
        let obs_len = slots[0].env.layout().len();
        let failed_step = Some("no episode has started".to_owned());
        Self { out: BatchStep::sized(slots.len(), obs_len), obs_len, slots, mode, failed_step }
    }

    pub fn num_envs(&self) -> usize {
        self.slots.len()
    }

    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }

    /// The config every sub-environment was built from.
    pub fn config(&self) -> &AgentEnvConfig {
        self.slots[0].env.config()
    }

    /// The full state of every sub-environment.
    pub fn snapshot(&self) -> BatchSnapshot {
        let slots =
            self.slots.iter().map(|s| SlotSnapshot { env: s.env.snapshot(), needs_reset: s.needs_reset }).collect();
        BatchSnapshot { mode: self.mode, slots, failed_step: self.failed_step.clone() }
    }

    /// A batch in exactly the state of `snapshot`'s (sub-environments restored in parallel), its registered
    /// drivers built from `registries` (one shared, or one per environment, as for [`new`](Self::new)).
    pub fn restore(snapshot: &BatchSnapshot, registries: &[DriverRegistry]) -> Result<Self, EnvError> {
        if snapshot.slots.is_empty() {
            return Err(EnvError::config("num_envs", "a snapshot needs at least one environment"));
        }
        if snapshot.slots.len() > MAX_NUM_ENVS {
            return Err(EnvError::config(
                "num_envs",
                format!("must be in 1..={MAX_NUM_ENVS}, got {}", snapshot.slots.len()),
            ));
        }
        ensure_pool_for(snapshot.slots.len())?;
        let count = snapshot.slots.len();
        let slots = snapshot
            .slots
            .par_iter()
            .with_min_len(ENVS_PER_TASK)
            .enumerate()
            .map(|(i, s)| {
                AgentEnv::restore(&s.env, registry_of(registries, i, count)?.clone()).map(|env| Slot {
                    env,
                    needs_reset: s.needs_reset,
                    spare_info: None,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut batch = Self::of_slots(slots, snapshot.mode);
        batch.failed_step.clone_from(&snapshot.failed_step);
        Ok(batch)
    }

    pub fn obs_len(&self) -> usize {
        self.obs_len
    }

    pub fn envs(&self) -> impl Iterator<Item = &AgentEnv> {
        self.slots.iter().map(|s| &s.env)
    }

    /// What the last [`step`](Self::step) or [`step_meta`](Self::step_meta) returned, read beside the
    /// sub-environments (whose states are the reset ones where a row's info is `None`).
    pub fn last_step(&self) -> &BatchStep {
        &self.out
    }

    /// The request each sub-environment's driven vehicle's driver, if it is named `driver`, will put to
    /// its predictor at the next step ([`Simulation::prediction_request`](crate::Simulation::prediction_request)),
    /// for one batched call that answers them all (then [`supply_prediction`](Self::supply_prediction));
    /// `None` for a sub-environment that autoresets at the next step or whose driver makes none.
    pub fn prediction_requests<'a>(&'a self, driver: &'a str) -> impl Iterator<Item = Option<PredictionRequest<'a>>> {
        self.slots.iter().map(move |s| {
            if s.needs_reset || self.failed_step.is_some() {
                return None;
            }
            let (role, sim) = (s.env.driven_role()?, s.env.simulation());
            (sim.driver_name(role) == driver).then(|| sim.prediction_request(role)).flatten()
        })
    }

    /// Hands sub-environment `index`'s driven vehicle's driver the answer to its request of
    /// [`prediction_requests`](Self::prediction_requests) for the next step.
    pub fn supply_prediction(&mut self, index: usize, positions: Vec<[f64; 2]>) -> Result<(), EnvError> {
        let count = self.slots.len();
        let slot = self
            .slots
            .get_mut(index)
            .ok_or_else(|| EnvError::config("index", format!("no environment {index} in a batch of {count}")))?;
        slot.env.supply_prediction(positions)
    }

    /// Resets every environment; environment `i` draws its scenario from `seeds[i]` when seeds are
    /// given (one per environment), else continues its own random stream (stream `i` of seed 0 until a
    /// seeded reset: the environments of a new batch never play one episode in lockstep).
    pub fn reset(&mut self, seeds: Option<&[u64]>) -> Result<Vec<f32>, EnvError> {
        if let Some(seeds) = seeds {
            if seeds.len() != self.slots.len() {
                return Err(EnvError::config(
                    "seed",
                    format!("expected {} seeds (one per environment), got {}", self.slots.len(), seeds.len()),
                ));
            }
        }
        ensure_pool_for(self.slots.len())?;
        // Every environment resets even when another fails (as in `step_with`).
        let results: Vec<Result<Vec<f32>, EnvError>> = self
            .slots
            .par_iter_mut()
            .with_min_len(ENVS_PER_TASK)
            .enumerate()
            .map(|(i, s)| {
                s.needs_reset = false;
                s.env.reset(seeds.map(|v| v[i]), None).map(|mut o| o.remove(0))
            })
            .collect();
        let mut obs = Vec::with_capacity(self.slots.len() * self.obs_len);
        for (i, result) in results.into_iter().enumerate() {
            match result {
                Ok(o) => obs.extend_from_slice(&o),
                Err(e) => {
                    self.failed_step = Some(format!("environment {i} failed a reset that the others took"));
                    return Err(e.in_environment(i, "the other environments were reset, so reset again"));
                }
            }
        }
        self.failed_step = None;
        Ok(obs)
    }

    /// Steps every environment with its normalised action (`actions.len() == num_envs`).
    pub fn step(&mut self, actions: &[[f64; 2]]) -> Result<&BatchStep, EnvError> {
        self.check_actions(actions)?;
        self.step_with(actions, AgentEnv::step_one_into)
    }

    /// The error [`step`](Self::step) gives `actions` before stepping anything, if any (so that a caller
    /// can check them before work of its own, such as answering the drivers' prediction requests).
    pub fn check_actions(&self, actions: &[[f64; 2]]) -> Result<(), EnvError> {
        if actions.len() != self.slots.len() {
            return Err(EnvError::InvalidAction {
                vehicle: "batch".into(),
                reason: format!("expected {} actions, got {}", self.slots.len(), actions.len()),
            });
        }
        if let Some((i, a)) = actions.iter().enumerate().find(|(_, a)| !(a[0].is_finite() && a[1].is_finite())) {
            return Err(EnvError::InvalidAction {
                vehicle: format!("environment {i}"),
                reason: format!("action must be finite, got {a:?}"),
            });
        }
        Ok(())
    }

    /// Steps every environment with its meta-action index (`actions.len() == num_envs`).
    pub fn step_meta(&mut self, actions: &[usize]) -> Result<&BatchStep, EnvError> {
        self.check_meta_actions(actions)?;
        self.step_with(actions, |env, &a, obs, info| env.step_meta_one_into(a, obs, info))
    }

    /// The error [`step_meta`](Self::step_meta) gives `actions` before stepping anything, if any.
    pub fn check_meta_actions(&self, actions: &[usize]) -> Result<(), EnvError> {
        if actions.len() != self.slots.len() {
            return Err(EnvError::InvalidAction {
                vehicle: "batch".into(),
                reason: format!("expected {} actions, got {}", self.slots.len(), actions.len()),
            });
        }
        if let Some((i, a)) = actions.iter().enumerate().find(|(_, &a)| a >= super::META_ACTIONS.len()) {
            return Err(EnvError::InvalidAction {
                vehicle: format!("environment {i}"),
                reason: format!("meta-action must be in 0..{}, got {a}", super::META_ACTIONS.len()),
            });
        }
        Ok(())
    }

    /// Steps (or autoresets) every environment into the kept [`BatchStep`], `act` applying its action and
    /// writing its observation and info.
    fn step_with<A: Sync>(
        &mut self,
        actions: &[A],
        act: impl Fn(&mut AgentEnv, &A, &mut [f32], &mut StepInfo) -> Result<OneStep, EnvError> + Sync,
    ) -> Result<&BatchStep, EnvError> {
        if let Some(failure) = &self.failed_step {
            return Err(EnvError::State(format!("{failure}: call reset() before step()")));
        }
        ensure_pool_for(self.slots.len())?;
        let (mode, obs_len) = (self.mode, self.obs_len);
        let out = &mut self.out;
        // Every sub-environment runs its step even when another fails (no short-circuit), so that the
        // batch is in one known state afterwards, and the failure reported is the lowest index's.
        let first_failure = self
            .slots
            .par_iter_mut()
            .enumerate()
            .zip(actions)
            .zip(out.observations.par_chunks_mut(obs_len))
            .zip(out.final_observations.par_chunks_mut(obs_len))
            .zip(out.infos.par_iter_mut())
            .zip(out.rewards.par_iter_mut())
            .zip(out.terminated.par_iter_mut())
            .zip(out.truncated.par_iter_mut())
            .zip(out.has_final_observation.par_iter_mut())
            .with_min_len(ENVS_PER_TASK)
            .filter_map(|(((((((((i, s), a), obs), final_obs), info), reward), terminated), truncated), has_final)| {
                let mut run = || -> Result<(), EnvError> {
                    *has_final = false;
                    if s.needs_reset {
                        s.needs_reset = false;
                        obs.copy_from_slice(&s.env.reset(None, None)?[0]);
                        s.spare_info = info.take();
                        (*reward, *terminated, *truncated) = (0.0, false, false);
                        return Ok(());
                    }
                    let info = info.get_or_insert_with(|| s.spare_info.take().unwrap_or_default());
                    let step = act(&mut s.env, a, obs, info)?;
                    (*reward, *terminated, *truncated) = (step.reward, step.terminated, step.truncated);
                    if step.terminated || step.truncated {
                        match mode {
                            AutoresetMode::NextStep => s.needs_reset = true,
                            AutoresetMode::SameStep => {
                                final_obs.copy_from_slice(obs);
                                *has_final = true;
                                obs.copy_from_slice(&s.env.reset(None, None)?[0]);
                            }
                        }
                    }
                    Ok(())
                };
                run().err().map(|e| (i, e))
            })
            .min_by_key(|(i, _)| *i);
        if let Some((i, e)) = first_failure {
            self.failed_step = Some(format!("environment {i} failed a step that the others took"));
            return Err(e.in_environment(i, "the other environments took the step, so reset before stepping again"));
        }
        Ok(&self.out)
    }
}
