//! Full-state snapshots of a [`Simulation`]: what it carries between steps (vehicles, histories,
//! drivers' states, clock, random generator), written and restored at the cost of the state's size.

use controller::validation::shown;
use controller::{ControlInput, VehicleState, MAX_POSITION_M};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{EpisodeStart, Role, Simulation, Vehicle};
use crate::drivers::DriverState;
use crate::error::EnvError;
use crate::scenario::{require_reachable, Scenario};

/// A vehicle's part of a [`SimulationSnapshot`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleSnapshot {
    pub state: VehicleState,
    /// Positions `history_dt_s` apart, oldest first, last = current.
    pub history: Vec<[f64; 2]>,
    pub last_input: ControlInput,
    /// [`Simulation::driver_name`]: a snapshot is restored only into a simulation with the same drivers
    /// (two drivers can keep the same kind of state, as every MPC driver does).
    pub driver_name: String,
    /// The driver's state ([`Driver::state`]); `None` for an externally driven vehicle.
    pub driver: Option<DriverState>,
}

/// Everything a [`Simulation`] carries between steps besides its config:
/// [`Simulation::restore`] on a simulation of the same config and drivers continues exactly like the
/// one [`Simulation::snapshot`] was read from, at the cost of the state's size (nothing is replayed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationSnapshot {
    /// `None` before the first reset (then only the random generator matters).
    pub scenario: Option<Scenario>,
    pub time_s: f64,
    pub steps_taken: usize,
    pub terminated: bool,
    pub rng: RngState,
    pub ev: VehicleSnapshot,
    pub tv: VehicleSnapshot,
}

/// The position of a simulation's random generator (ChaCha8: seed, stream, word position), so that a copy
/// draws the same scenarios at its next resets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    seed: [u8; 32],
    stream: u64,
    /// The 128-bit word position as `[high, low]` (JSON numbers stop at 64 bits).
    word_pos: [u64; 2],
}

impl Simulation {
    /// The random generator's current position (only resets draw from it).
    pub fn rng_state(&self) -> RngState {
        let word_pos = self.rng.get_word_pos();
        RngState {
            seed: self.rng.get_seed(),
            stream: self.rng.get_stream(),
            word_pos: [(word_pos >> 64) as u64, word_pos as u64],
        }
    }

    /// See [`SimulationSnapshot`].
    pub fn snapshot(&self) -> SimulationSnapshot {
        let vehicle = |v: &Vehicle| VehicleSnapshot {
            state: v.state,
            history: v.history.clone(),
            last_input: v.last_input,
            driver_name: v.driver_name().to_owned(),
            driver: v.driver.as_ref().map(|d| d.state()),
        };
        SimulationSnapshot {
            scenario: self.scenario.clone(),
            time_s: self.time_s,
            steps_taken: self.steps_taken,
            terminated: self.terminated,
            rng: self.rng_state(),
            ev: vehicle(&self.ev),
            tv: vehicle(&self.tv),
        }
    }

    /// Puts this simulation in `state` (see [`SimulationSnapshot`]): its scenario's reset gives the drivers
    /// their tasks, then the vehicles, drivers, clock and random generator take the state's values. A state
    /// that does not fit this simulation (a history of another length, another driver, a driver's state of
    /// another kind, a non-finite value, a clock that disagrees with the step count) is
    /// an error naming the field, after which no episode is under way: the simulation must be reset.
    pub fn restore(&mut self, state: &SimulationSnapshot) -> Result<(), EnvError> {
        let restored = self.restore_parts(state);
        if restored.is_err() {
            self.abandon_episode();
        }
        restored
    }

    fn restore_parts(&mut self, state: &SimulationSnapshot) -> Result<(), EnvError> {
        let Some(scenario) = &state.scenario else {
            // Never reset: only the random generator has a position.
            self.scenario = None;
            self.set_rng_state(&state.rng);
            return Ok(());
        };
        self.place(scenario.clone(), EpisodeStart::Restored)?;
        let len = self.config.history_len;
        // The clock is the step count's: a step sets it to `steps_taken * control_period_s`.
        let clock = state.steps_taken as f64 * self.config.control_period_s;
        if !(state.time_s.is_finite() && (state.time_s - clock).abs() <= 1e-9 * clock.max(1.0)) {
            return Err(EnvError::config(
                "state.time_s",
                format!("must be steps_taken x control_period_s = {} s, got {} s", shown(clock), shown(state.time_s)),
            ));
        }
        let on_the_map = |p: &[f64; 2]| p.iter().all(|c| c.abs() <= MAX_POSITION_M);
        for (vehicle, snapshot, role) in [(&mut self.ev, &state.ev, Role::Ev), (&mut self.tv, &state.tv, Role::Tv)] {
            let field = |name: &str| format!("state.{}.{name}", role.as_str());
            require_reachable(field("state"), &snapshot.state)?;
            if !snapshot.last_input.is_finite() {
                return Err(EnvError::config(field("last_input"), "must be finite"));
            }
            if snapshot.history.len() != len || !snapshot.history.iter().all(on_the_map) {
                return Err(EnvError::config(
                    field("history"),
                    format!("needs {len} positions within {MAX_POSITION_M} m"),
                ));
            }
            if snapshot.driver_name != vehicle.driver_name() {
                return Err(EnvError::config(
                    field("driver_name"),
                    format!(
                        "the snapshot's driver is `{}`, this simulation's `{}`",
                        snapshot.driver_name,
                        vehicle.driver_name()
                    ),
                ));
            }
            match (vehicle.driver.as_mut(), &snapshot.driver) {
                (Some(driver), Some(driver_state)) => driver.set_state(driver_state)?,
                (None, None) => {}
                (Some(_), None) => return Err(EnvError::config(field("driver"), "the vehicle has a driver")),
                (None, Some(_)) => return Err(EnvError::config(field("driver"), "the vehicle has no driver")),
            }
            vehicle.state = snapshot.state;
            vehicle.history.clone_from(&snapshot.history);
            vehicle.last_input = snapshot.last_input;
        }
        self.time_s = state.time_s;
        self.steps_taken = state.steps_taken;
        self.terminated = state.terminated;
        self.set_rng_state(&state.rng);
        Ok(())
    }

    /// Puts the random generator at `state` (see [`rng_state`](Self::rng_state)).
    pub fn set_rng_state(&mut self, state: &RngState) {
        let mut rng = ChaCha8Rng::from_seed(state.seed);
        rng.set_stream(state.stream);
        rng.set_word_pos(((state.word_pos[0] as u128) << 64) | state.word_pos[1] as u128);
        self.rng = rng;
    }
}
