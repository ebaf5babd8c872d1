//! Many simulations stepped in parallel (rayon), for vectorised environments and evaluations.

use controller::ControlInput;
use rayon::prelude::*;

use crate::error::EnvError;
use crate::simulation::{Simulation, StepRecord};
use crate::trajectory::{rollout, Trajectory};

/// Independent simulations stepped together; each keeps its own drivers and random generator.
pub struct BatchSimulation {
    sims: Vec<Simulation>,
}

/// External inputs for one simulation's step (`None` = the vehicle's driver).
pub type BatchAction = (Option<ControlInput>, Option<ControlInput>);

impl BatchSimulation {
    pub fn new(sims: Vec<Simulation>) -> Self {
        Self { sims }
    }

    /// `n` simulations built by `make(i)`.
    pub fn from_fn(n: usize, make: impl Fn(usize) -> Result<Simulation, EnvError>) -> Result<Self, EnvError> {
        (0..n).map(make).collect::<Result<Vec<_>, _>>().map(Self::new)
    }

    pub fn len(&self) -> usize {
        self.sims.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sims.is_empty()
    }

    pub fn sims(&self) -> &[Simulation] {
        &self.sims
    }

    pub fn sims_mut(&mut self) -> &mut [Simulation] {
        &mut self.sims
    }

    /// Resets simulation `i` with `seeds[i]`.
    pub fn reset(&mut self, seeds: &[u64]) -> Result<(), EnvError> {
        check_len("seeds", seeds.len(), self.sims.len())?;
        self.sims.par_iter_mut().zip(seeds).try_for_each(|(sim, &seed)| sim.reset(Some(seed)).map(|_| ()))
    }

    /// Steps every simulation once, in parallel; one result per simulation.
    pub fn step(&mut self, actions: &[BatchAction]) -> Result<Vec<Result<StepRecord, EnvError>>, EnvError> {
        check_len("actions", actions.len(), self.sims.len())?;
        Ok(self.sims.par_iter_mut().zip(actions).map(|(sim, &(ev, tv))| sim.step(ev, tv)).collect())
    }

    /// Resets simulation `i` with `seeds[i]` and rolls it out with its drivers, in parallel.
    pub fn rollout(&mut self, seeds: &[u64], max_steps: usize) -> Result<Vec<Result<Trajectory, EnvError>>, EnvError> {
        check_len("seeds", seeds.len(), self.sims.len())?;
        Ok(self
            .sims
            .par_iter_mut()
            .zip(seeds)
            .map(|(sim, &seed)| {
                sim.reset(Some(seed))?;
                rollout(sim, max_steps)
            })
            .collect())
    }
}

fn check_len(what: &str, got: usize, expected: usize) -> Result<(), EnvError> {
    if got == expected {
        Ok(())
    } else {
        Err(EnvError::InvalidAction {
            vehicle: "batch".into(),
            reason: format!("{what}: expected {expected} entries, got {got}"),
        })
    }
}
