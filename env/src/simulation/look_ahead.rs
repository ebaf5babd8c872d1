//! The other vehicle's true future for an oracle driver: a copy of its driver run ahead with the
//! requesting vehicle frozen, and the reuse of that look-ahead from one control period to the next.

use std::collections::VecDeque;

use controller::{ControlInput, VehicleState};
use nalgebra::Vector4;

use super::{clip, plant_step, Vehicle};
use crate::config::SimConfig;
use crate::drivers::{Driver, DriverContext};
use crate::error::EnvError;
use crate::Role;

/// Where the requesting vehicle is frozen during a look-ahead, and the simulation's clock.
#[derive(Clone, Copy)]
pub(super) struct Requester<'a> {
    pub state: VehicleState,
    pub history: &'a [[f64; 2]],
    /// The simulation's step count and time now.
    pub steps_taken: usize,
    pub time_s: f64,
}

/// A look-ahead of `path.len()` control periods: the copy of the simulated vehicle's driver after its
/// last act, and the states and inputs it drove through.
#[derive(Clone)]
pub(super) struct LookAhead {
    /// The simulation's step count when the look-ahead starts.
    start_step: usize,
    /// The vehicle's state and last input at the start.
    start: (VehicleState, ControlInput),
    /// State after each period and the input applied in it.
    path: VecDeque<(Vector4<f64>, ControlInput)>,
    driver: Box<dyn Driver>,
}

impl LookAhead {
    /// Runs a copy of `vehicle`'s driver `steps` control periods ahead; `None` if `vehicle` has no driver
    /// (its future depends on the caller).
    pub fn run(
        config: &SimConfig,
        vehicle: &Vehicle,
        requester: Requester<'_>,
        steps: usize,
    ) -> Result<Option<Self>, EnvError> {
        let Some(driver) = vehicle.driver.as_ref() else { return Ok(None) };
        let mut look_ahead = Self {
            start_step: requester.steps_taken,
            start: (vehicle.state, vehicle.last_input),
            path: VecDeque::with_capacity(steps + 1),
            driver: driver.clone_box(),
        };
        for _ in 0..steps {
            look_ahead.extend(config, vehicle, requester)?;
        }
        Ok(Some(look_ahead))
    }

    /// The look-ahead for the simulation as it is now, reusing `kept` (made at this step or the one
    /// before) when that gives the same periods bit for bit: `vehicle` has driven exactly its first
    /// period since (same state and input) and its driver reads nothing of the requester, so the
    /// periods it shares with a new look-ahead are the same. One period is then added at the end instead
    /// of running `steps` anew.
    pub fn reuse_or_run(
        kept: Option<Self>,
        config: &SimConfig,
        vehicle: &Vehicle,
        requester: Requester<'_>,
        steps: usize,
    ) -> Result<Option<Self>, EnvError> {
        let reusable = vehicle.driver.as_ref().is_some_and(|d| d.reads_only_own_vehicle());
        match kept.filter(|k| reusable && k.path.len() == steps && steps > 0) {
            Some(k) if k.start_step == requester.steps_taken && k.start == (vehicle.state, vehicle.last_input) => {
                Ok(Some(k))
            }
            Some(mut k)
                if k.start_step + 1 == requester.steps_taken
                    && (VehicleState::from_vector(&k.path[0].0), k.path[0].1)
                        == (vehicle.state, vehicle.last_input) =>
            {
                k.start_step += 1;
                k.start = (vehicle.state, vehicle.last_input);
                k.path.pop_front();
                k.extend(config, vehicle, requester)?;
                Ok(Some(k))
            }
            _ => Self::run(config, vehicle, requester, steps),
        }
    }

    /// The positions of the periods ahead, nearest first.
    pub fn positions(&self) -> Vec<[f64; 2]> {
        self.path.iter().map(|(state, _)| [state[0], state[1]]).collect()
    }

    /// Adds one period at the end: the driver acts from the last state, at the simulation time that
    /// period will have (the clock's own formula, so that a reused period is the one a new look-ahead
    /// would give).
    fn extend(&mut self, config: &SimConfig, vehicle: &Vehicle, requester: Requester<'_>) -> Result<(), EnvError> {
        let ahead = self.path.len();
        let (mut state, last_input) = self.path.back().copied().unwrap_or((self.start.0.to_vector(), self.start.1));
        let time_s =
            if ahead == 0 { requester.time_s } else { (self.start_step + ahead) as f64 * config.control_period_s };
        let ctx = DriverContext {
            time_s,
            own: VehicleState::from_vector(&state),
            other: requester.state,
            other_history: requester.history,
            // The simulated vehicle's history is not advanced ahead: the oracle's look-ahead drivers are
            // the other vehicle's own, which read it only through their predictors.
            own_history: &vehicle.history,
            history_dt_s: config.history_dt_s,
            other_future: None,
            previous_input: last_input,
            road: &config.road,
        };
        let mpc = if vehicle.role == Role::Ev { &config.ev_mpc } else { &config.tv_mpc };
        let u = clip(self.driver.act(&ctx)?.input, mpc);
        let steering = config.vehicle.held_steering(u.steer);
        for _ in 0..config.substeps_per_period() {
            state = plant_step(&config.vehicle, &state, u.accel, &steering, config.integration_step_s);
        }
        self.path.push_back((state, u));
        Ok(())
    }
}
