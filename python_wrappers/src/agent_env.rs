//! `AgentEnv`: one Rust simulation driven by one or two agents, behind the Gymnasium and PettingZoo forms.

use std::sync::Mutex;

use env::agent::{AgentEnv as RustAgentEnv, AgentEnvConfig, AgentEnvSnapshot, SnapshotKind};
use env::{DriverName, Role, Scenario};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::arrays;
use crate::drivers::{check_copyable, clone_specs, factory, registry, DriverSpec, PredictorObjects};
use crate::errors::{guarded, lock, parse_config, to_py, ConfigError, EpisodeStateError, InvalidActionError};
use crate::frames::frame;
use crate::infos::{info_dict, InfoOptions};
use crate::snapshots::{config_difference, read_snapshot, reduced, state_bytes, state_json, Reduced};

/// A simulation's current states, time, step count and driver names as a dict (see ``AgentEnv.vehicle_states``).
pub(crate) fn vehicle_states_dict<'py>(py: Python<'py>, sim: &env::Simulation) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("ev_state", <[f64; 4]>::from(sim.state(Role::Ev)))?;
    d.set_item("tv_state", <[f64; 4]>::from(sim.state(Role::Tv)))?;
    d.set_item("time_s", sim.time_s())?;
    d.set_item("step", sim.steps_taken())?;
    d.set_item("ev_driver", sim.driver_name(Role::Ev))?;
    d.set_item("tv_driver", sim.driver_name(Role::Tv))?;
    Ok(d)
}

/// `(observation, reward, terminated, truncated, info)` of a single agent's step.
type OneStepResult<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>);

/// `(observations, rewards, terminated, truncated, infos)` of one step, an observation, reward and info
/// per agent (each info its own dict, so that one agent's wrapper editing it leaves the other's alone).
type StepResult<'py> = (Vec<Bound<'py, PyArray1<f32>>>, Vec<f64>, bool, bool, Vec<Bound<'py, PyDict>>);

fn role(name: &str) -> PyResult<Role> {
    match name {
        "ev" => Ok(Role::Ev),
        "tv" => Ok(Role::Tv),
        _ => Err(ConfigError::new_err(format!("invalid vehicle `{name}`: expected \"ev\" or \"tv\""))),
    }
}

fn scenario(name: Option<&str>) -> PyResult<Option<Scenario>> {
    match name {
        None | Some("random") => Ok(None),
        Some("paper") => Ok(Some(Scenario::paper())),
        Some(other) => Err(ConfigError::new_err(format!(
            "invalid option `scenario`: `{other}` (expected \"paper\" or \"random\")"
        ))),
    }
}

fn step_result<'py>(py: Python<'py>, step: env::agent::AgentStep, options: InfoOptions) -> PyResult<StepResult<'py>> {
    let infos = step.observations.iter().map(|_| info_dict(py, &step.info, options)).collect::<PyResult<_>>()?;
    let obs = step.observations.into_iter().map(|o| arrays::observation(py, o)).collect();
    Ok((obs, step.rewards, step.terminated, step.truncated, infos))
}

fn one_step_result<'py>(
    py: Python<'py>,
    mut step: env::agent::AgentStep,
    options: InfoOptions,
) -> PyResult<OneStepResult<'py>> {
    if step.observations.len() != 1 {
        return Err(EpisodeStateError::new_err("step_one needs an environment with one agent"));
    }
    let info = info_dict(py, &step.info, options)?;
    let obs = arrays::observation(py, step.observations.swap_remove(0));
    Ok((obs, step.rewards[0], step.terminated, step.truncated, info))
}

/// `(a, delta)` from a float32 or float64 array of shape `(2,)`; anything else is an `InvalidActionError`
/// (the Python forms convert other action types first). Finiteness is the Rust environment's to check.
fn action_pair(action: &Bound<'_, PyAny>) -> PyResult<[f64; 2]> {
    let pair = if let Ok(a) = action.cast::<PyArray1<f32>>() {
        let a = a.readonly();
        match a.as_slice() {
            Ok(&[x, y]) => Some([f64::from(x), f64::from(y)]),
            _ => None,
        }
    } else if let Ok(a) = action.cast::<PyArray1<f64>>() {
        let a = a.readonly();
        match a.as_slice() {
            Ok(&[x, y]) => Some([x, y]),
            _ => None,
        }
    } else {
        None
    };
    pair.ok_or_else(|| InvalidActionError::new_err("action must be a contiguous float array of shape (2,)"))
}

/// One simulation controlled by one or two agents through normalised actions. The Rust value sits in a
/// mutex because pyo3 classes must be `Sync` and drivers are only `Send`.
#[pyclass(module = "lanechange_mpc._core")]
pub struct AgentEnv {
    inner: Mutex<RustAgentEnv>,
    timing: bool,
    /// The specs the registry was built from, so that a pickled copy can rebuild it.
    drivers: Vec<DriverSpec>,
}

#[pymethods]
impl AgentEnv {
    /// :param config_json: an ``AgentEnvConfig`` as JSON (missing fields take their defaults).
    /// :param timing: add the MPC drivers' wall-clock ``solve_time_us`` to ``info``.
    /// :param drivers: ``(name, predictor, mpc_json)`` of MPC drivers with Python predictors that the
    ///     config's driver names and the baselines may use.
    #[new]
    #[pyo3(signature = (config_json, timing = false, drivers = Vec::new()))]
    fn new(py: Python<'_>, config_json: &str, timing: bool, drivers: Vec<DriverSpec>) -> PyResult<Self> {
        let config: AgentEnvConfig = parse_config("environment config", config_json)?;
        let registry = registry(py, &drivers, PredictorObjects::Given)?;
        Ok(Self { inner: Mutex::new(guarded(|| RustAgentEnv::with_registry(config, registry))?), timing, drivers })
    }

    /// A copy in the same state (drivers, warm starts, random generator, step count), at the cost of the
    /// state's size: no replay. Not for an environment with Python-predictor drivers (a ``ConfigError``
    /// says what to do instead).
    ///
    /// :param timing: whether the copy's infos carry solve times (``None``: as this environment's), since
    ///     a restored snapshot takes the setting of the environment it is restored into.
    #[pyo3(signature = (timing = None))]
    fn copy(&self, py: Python<'_>, timing: Option<bool>) -> PyResult<Self> {
        check_copyable(!self.drivers.is_empty())?;
        let env = lock(&self.inner)?.clone();
        let timing = timing.unwrap_or(self.timing);
        Ok(Self { inner: Mutex::new(env), timing, drivers: clone_specs(py, &self.drivers) })
    }

    /// The dotted path of the first config field in which ``other`` differs from this environment
    /// (``None`` if none does): ``set_state`` refuses a snapshot of an environment configured otherwise.
    fn config_difference(&self, other: &Self) -> PyResult<Option<String>> {
        if std::ptr::eq(self, other) {
            return Ok(None);
        }
        let (mine, theirs) = (lock(&self.inner)?, lock(&other.inner)?);
        Ok(config_difference(mine.config(), theirs.config()))
    }

    /// Pickled as its full-state snapshot in binary form (see :meth:`get_state_bytes`).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py, Vec<DriverSpec>>> {
        let drivers = clone_specs(py, &self.drivers);
        reduced(&py.get_type::<Self>(), lock(&self.inner)?.snapshot().to_bytes(), self.timing, drivers)
    }

    /// Adds an MPC driver with a Python predictor (a ``(name, predictor, mpc_json)`` spec) for
    /// :meth:`baseline_action`.
    fn register_driver(&mut self, py: Python<'_>, spec: DriverSpec) -> PyResult<()> {
        let (name, factory) = factory(py, &spec, PredictorObjects::Given)?;
        lock(&self.inner)?.register_driver(&name, factory).map_err(to_py)?;
        self.drivers.push(spec);
        Ok(())
    }

    /// The environment's full state as versioned JSON (config, vehicles, histories, drivers' plans and warm
    /// starts, clock, step count, random generator, the episode's record, meta-action and baseline
    /// drivers), restored by :meth:`from_state` without replaying anything.
    fn get_state(&self) -> PyResult<String> {
        state_json(&lock(&self.inner)?.snapshot())
    }

    /// The state of :meth:`get_state` in a compact binary form (versioned, validated when read; bit for
    /// bit, so floats survive exactly): what pickling uses.
    fn get_state_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        state_bytes(py, lock(&self.inner)?.snapshot().to_bytes())
    }

    /// An environment in exactly the state that :meth:`get_state` (``str``) or :meth:`get_state_bytes`
    /// (``bytes``) returned; ``drivers`` as for the constructor (the registered drivers the state names).
    #[staticmethod]
    #[pyo3(signature = (state, timing = false, drivers = Vec::new()))]
    fn from_state(py: Python<'_>, state: &Bound<'_, PyAny>, timing: bool, drivers: Vec<DriverSpec>) -> PyResult<Self> {
        let snapshot = read_snapshot(SnapshotKind::AgentEnv, "environment state", state, AgentEnvSnapshot::from_bytes)?;
        let registry = registry(py, &drivers, PredictorObjects::Given)?;
        let env = py.detach(|| guarded(|| RustAgentEnv::restore(&snapshot, registry)))?;
        Ok(Self { inner: Mutex::new(env), timing, drivers })
    }

    /// Length of one agent's observation vector.
    #[getter]
    fn obs_len(&self) -> PyResult<usize> {
        Ok(lock(&self.inner)?.layout().len())
    }

    /// ``(low, high, names)`` of the observation entries.
    fn obs_spec(&self) -> PyResult<(Vec<f32>, Vec<f32>, Vec<String>)> {
        let layout = lock(&self.inner)?.layout();
        let (lo, hi) = layout.bounds();
        Ok((lo, hi, layout.names()))
    }

    /// Starts an episode; returns one observation per agent.
    #[pyo3(signature = (seed = None, scenario = None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
        scenario: Option<&str>,
    ) -> PyResult<Vec<Bound<'py, PyArray1<f32>>>> {
        let scenario = self::scenario(scenario)?;
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let obs = py.detach(|| guarded(|| env.reset(seed, scenario)))?;
        Ok(obs.into_iter().map(|o| arrays::observation(py, o)).collect())
    }

    /// Applies one normalised action per agent; returns ``(observations, rewards, terminated,
    /// truncated, info)`` (truncated after ``max_episode_steps``).
    fn step<'py>(&self, py: Python<'py>, actions: Vec<[f64; 2]>) -> PyResult<StepResult<'py>> {
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step(&actions)))?;
        step_result(py, step, InfoOptions::of(env.config(), self.timing))
    }

    /// The single agent's step with a float array ``(a, delta)`` (float32 or float64, shape ``(2,)``):
    /// what :meth:`step` returns, unwrapped from the per-agent lists. The Gymnasium form's hot path.
    fn step_one<'py>(&self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<OneStepResult<'py>> {
        let pair = action_pair(action)?;
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step(&[pair])))?;
        one_step_result(py, step, InfoOptions::of(env.config(), self.timing))
    }

    /// The single agent's step with a meta-action index: what :meth:`step_one` returns.
    fn step_meta_one<'py>(&self, py: Python<'py>, action: usize) -> PyResult<OneStepResult<'py>> {
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step_meta(&[action])))?;
        one_step_result(py, step, InfoOptions::of(env.config(), self.timing))
    }

    /// Applies one meta-action index per agent (``action="meta"``); returns what :meth:`step` returns.
    fn step_meta<'py>(&self, py: Python<'py>, actions: Vec<usize>) -> PyResult<StepResult<'py>> {
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step_meta(&actions)))?;
        step_result(py, step, InfoOptions::of(env.config(), self.timing))
    }

    /// The normalised action a driver (built in or registered) would take for a vehicle now.
    fn baseline_action(&self, py: Python<'_>, vehicle: &str, driver: &str) -> PyResult<[f64; 2]> {
        let (vehicle, driver) = (role(vehicle)?, DriverName::from(driver));
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        py.detach(|| guarded(|| env.baseline_action(vehicle, &driver)))
    }

    /// An RGB frame, ``uint8`` of shape ``(height, width, 3)``, with ``hud`` text lines in its top-left
    /// corner.
    #[pyo3(signature = (width, height, hud = Vec::new()))]
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
        hud: Vec<String>,
    ) -> PyResult<Bound<'py, PyAny>> {
        frame(py, &*lock(&self.inner)?, width, height, &hud)
    }

    /// Evaluation metrics of the current episode so far (JSON), as the baseline evaluation computes them.
    fn episode_metrics(&self) -> PyResult<String> {
        let inner = lock(&self.inner)?;
        let t = inner.trajectory().ok_or_else(|| EpisodeStateError::new_err("call reset first"))?;
        serde_json::to_string(&env::evaluation::EpisodeMetrics::from_trajectory(t))
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    }

    /// Current states ``{"ev_state": [x, y, psi, v], "tv_state": [...], "time_s", "step", "ev_driver", "tv_driver"}``
    /// (the keys of the step infos for the same quantities).
    fn vehicle_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        vehicle_states_dict(py, lock(&self.inner)?.simulation())
    }
}
