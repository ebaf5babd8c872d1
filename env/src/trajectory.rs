//! Whole episodes: [`rollout`] runs a simulation and collects a serde-serialisable [`Trajectory`].

use controller::{ControlInput, VehicleState};
use serde::{Deserialize, Serialize};

use crate::drivers::MpcStats;
use crate::error::EnvError;
use crate::geometry::Footprint;
use crate::road::Road;
use crate::scenario::Scenario;
use crate::simulation::{Role, Simulation, StepRecord};

/// One episode, start state included (`ev_states.len() == ev_inputs.len() + 1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Control period, seconds.
    pub dt: f64,
    /// The road and the vehicles' footprint the episode ran on.
    #[serde(default)]
    pub road: Road,
    #[serde(default)]
    pub footprint: Footprint,
    pub scenario: Scenario,
    pub ev_driver: String,
    pub tv_driver: String,
    /// `[x, y, psi, v]` after each step, start included.
    pub ev_states: Vec<VehicleState>,
    pub tv_states: Vec<VehicleState>,
    /// `[a, delta]` applied in each step.
    pub ev_inputs: Vec<ControlInput>,
    pub tv_inputs: Vec<ControlInput>,
    /// Per step, the EV driver's predicted TV positions `[x, y]` for the next control periods (empty if it
    /// does not predict).
    pub tv_predictions: Vec<Vec<[f64; 2]>>,
    pub ev_mpc: Vec<Option<MpcStats>>,
    pub tv_mpc: Vec<Option<MpcStats>>,
    /// Ellipse value of the EV around the TV for every state (start included).
    pub ellipse_values: Vec<f64>,
    /// Footprint distance for every state (start included), metres.
    #[serde(alias = "rectangle_distances")]
    pub distances_m: Vec<f64>,
    /// Footprints overlapped at some point.
    pub collision: bool,
    pub off_road: bool,
    pub min_ellipse_value: f64,
    #[serde(alias = "min_rectangle_distance")]
    pub min_distance_m: f64,
}

impl Trajectory {
    pub(crate) fn start(sim: &Simulation) -> Result<Self, EnvError> {
        let scenario = sim.scenario().ok_or_else(|| EnvError::State("call reset before rollout".into()))?.clone();
        let ev = sim.state(Role::Ev);
        let tv = sim.state(Role::Tv);
        let footprint = sim.config().footprint;
        let d = crate::geometry::rectangle_distance(&footprint.corners(&ev), &footprint.corners(&tv));
        let e = sim.ellipse_value();
        Ok(Self {
            dt: sim.config().control_period_s,
            road: sim.config().road,
            footprint,
            scenario,
            ev_driver: sim.driver_name(Role::Ev).to_string(),
            tv_driver: sim.driver_name(Role::Tv).to_string(),
            ev_states: vec![ev],
            tv_states: vec![tv],
            ev_inputs: Vec::new(),
            tv_inputs: Vec::new(),
            tv_predictions: Vec::new(),
            ev_mpc: Vec::new(),
            tv_mpc: Vec::new(),
            ellipse_values: vec![e],
            distances_m: vec![d],
            collision: d == 0.0,
            off_road: false,
            min_ellipse_value: e,
            min_distance_m: d,
        })
    }

    /// [`start`](Self::start) in the buffers of `old`, a finished episode's record, so that a later
    /// episode no longer than the longest before grows none of them.
    pub(crate) fn restart(old: Option<Trajectory>, sim: &Simulation) -> Result<Self, EnvError> {
        fn reuse<T>(fresh: &mut Vec<T>, mut old: Vec<T>) {
            old.clear();
            old.append(fresh);
            *fresh = old;
        }
        let mut next = Self::start(sim)?;
        if let Some(old) = old {
            reuse(&mut next.ev_states, old.ev_states);
            reuse(&mut next.tv_states, old.tv_states);
            reuse(&mut next.ev_inputs, old.ev_inputs);
            reuse(&mut next.tv_inputs, old.tv_inputs);
            reuse(&mut next.tv_predictions, old.tv_predictions);
            reuse(&mut next.ev_mpc, old.ev_mpc);
            reuse(&mut next.tv_mpc, old.tv_mpc);
            reuse(&mut next.ellipse_values, old.ellipse_values);
            reuse(&mut next.distances_m, old.distances_m);
        }
        Ok(next)
    }

    pub(crate) fn push(&mut self, r: StepRecord) {
        self.ev_states.push(r.ev_state);
        self.tv_states.push(r.tv_state);
        self.ev_inputs.push(r.ev_input);
        self.tv_inputs.push(r.tv_input);
        self.tv_predictions.push(r.ev_prediction_of_tv.unwrap_or_default());
        self.ev_mpc.push(r.ev_mpc);
        self.tv_mpc.push(r.tv_mpc);
        self.ellipse_values.push(r.ellipse_value);
        self.distances_m.push(r.distance_m);
        self.collision |= r.collision;
        self.off_road |= r.ev_off_road || r.tv_off_road;
        self.min_ellipse_value = self.min_ellipse_value.min(r.ellipse_value);
        self.min_distance_m = self.min_distance_m.min(if r.collision { 0.0 } else { r.distance_m });
    }

    /// Number of control periods simulated.
    pub fn len(&self) -> usize {
        self.ev_inputs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ev_inputs.is_empty()
    }
}

/// Runs up to `max_steps` control periods of an already reset simulation with both vehicles' drivers,
/// stopping early when the episode terminates.
pub fn rollout(sim: &mut Simulation, max_steps: usize) -> Result<Trajectory, EnvError> {
    rollout_with(sim, max_steps, |_| (None, None))
}

/// Like [`rollout`], with `actions` choosing each step's external inputs (`None` = the vehicle's driver).
pub fn rollout_with(
    sim: &mut Simulation,
    max_steps: usize,
    actions: impl FnMut(&Simulation) -> (Option<ControlInput>, Option<ControlInput>),
) -> Result<Trajectory, EnvError> {
    rollout_stopping(sim, max_steps, actions, || false).map(|(trajectory, _)| trajectory)
}

/// Like [`rollout`], abandoned (`None`) before any step at which `stop()` holds: for a caller that can be
/// interrupted, or whose result no longer matters.
pub fn rollout_until(
    sim: &mut Simulation,
    max_steps: usize,
    stop: impl Fn() -> bool,
) -> Result<Option<Trajectory>, EnvError> {
    let (trajectory, stopped) = rollout_stopping(sim, max_steps, |_| (None, None), stop)?;
    Ok((!stopped).then_some(trajectory))
}

/// The trajectory so far, and whether `stop()` ended it.
fn rollout_stopping(
    sim: &mut Simulation,
    max_steps: usize,
    mut actions: impl FnMut(&Simulation) -> (Option<ControlInput>, Option<ControlInput>),
    stop: impl Fn() -> bool,
) -> Result<(Trajectory, bool), EnvError> {
    let mut trajectory = Trajectory::start(sim)?;
    for _ in 0..max_steps {
        if stop() {
            return Ok((trajectory, true));
        }
        let (ev, tv) = actions(sim);
        let record = sim.step(ev, tv)?;
        let done = record.terminated;
        trajectory.push(record);
        if done {
            break;
        }
    }
    Ok((trajectory, false))
}
