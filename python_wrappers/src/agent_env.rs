//! `AgentEnv` and `BatchEnv`: the Rust environments behind the Gymnasium, PettingZoo and SB3 adapters.

use env::agent::{render_rgb, AgentEnv as RustAgentEnv, AgentEnvConfig, AgentEnvSnapshot, AutoresetMode, BatchAgentEnv, BatchSnapshot, StepInfo};
use env::{DriverKind, Role, Scenario};
use std::sync::{Mutex, MutexGuard};

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{parse_config, to_py, ConfigError, InvalidActionError};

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
        Some(other) => Err(ConfigError::new_err(format!("invalid option `scenario`: `{other}` (expected \"paper\" or \"random\")"))),
    }
}

fn array<'py>(py: Python<'py>, v: Vec<f32>) -> Bound<'py, PyArray1<f32>> {
    PyArray1::from_vec(py, v)
}

/// `info` as a Python dict (states as `[x, y, psi, v]` lists, inputs as `[a, delta]`). Wall-clock solve
/// times only with `timing`, so that by default the same seed and actions give identical infos.
fn info_dict<'py>(py: Python<'py>, info: &StepInfo, timing: bool) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let r = &info.record;
    d.set_item("time_s", r.time_s)?;
    d.set_item("step", r.step)?;
    d.set_item("distance_m", r.rectangle_distance)?;
    d.set_item("ellipse_value", r.ellipse_value)?;
    d.set_item("collision", r.collision)?;
    d.set_item("ev_off_road", r.ev_off_road)?;
    d.set_item("tv_off_road", r.tv_off_road)?;
    d.set_item("ev_state", <[f64; 4]>::from(r.ev_state))?;
    d.set_item("tv_state", <[f64; 4]>::from(r.tv_state))?;
    d.set_item("ev_input", <[f64; 2]>::from(r.ev_input))?;
    d.set_item("tv_input", <[f64; 2]>::from(r.tv_input))?;
    for (key, stats) in [("ev_mpc", &r.ev_mpc), ("tv_mpc", &r.tv_mpc)] {
        match stats {
            Some(s) => {
                let m = PyDict::new(py);
                m.set_item("status", status_name(s.status))?;
                m.set_item("backend", s.backend.name())?;
                m.set_item("clarabel_fallbacks", s.clarabel_fallbacks)?;
                m.set_item("iterations", s.iterations)?;
                if timing {
                    m.set_item("solve_time_us", s.solve_time_us)?;
                }
                m.set_item("max_safety_slack", s.max_safety_slack)?;
                d.set_item(key, m)?;
            }
            None => d.set_item(key, py.None())?,
        }
    }
    d.set_item("stage_costs", info.stage_costs.clone())?;
    Ok(d)
}

/// One simulation controlled by one or two agents through normalised actions. The Rust value sits in a
/// mutex because pyo3 classes must be `Sync` and drivers are only `Send`.
#[pyclass(module = "lanechange_mpc._core")]
pub struct AgentEnv {
    inner: Mutex<RustAgentEnv>,
    timing: bool,
}

/// The serde spelling of an MPC status, as in the CLI's JSON (`fallback_braking`).
fn status_name(status: controller::MpcStatus) -> String {
    serde_json::to_value(status).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default()
}

/// Largest frame side `render_rgb` accepts, pixels (a 8192 x 8192 frame is 200 MB).
pub(crate) const MAX_RENDER_SIDE: u32 = 8192;

/// Runs Rust work so that a panic (a bug) arrives as `InternalError` instead of pyo3's `PanicException`
/// (a `BaseException` that `except Exception` misses). The environment's lock is held outside, so it is
/// not poisoned; the episode should be reset.
fn guarded<T>(work: impl FnOnce() -> Result<T, env::EnvError>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)) {
        Ok(result) => result.map_err(to_py),
        Err(panic) => {
            let reason = panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned());
            Err(crate::errors::InternalError::new_err(format!(
                "internal error (please report it): {}; reset the environment before using it again",
                reason.unwrap_or_else(|| "a Rust panic".into())
            )))
        }
    }
}

/// Most HUD lines, and characters per line, a frame accepts (bounded drawing work).
pub const MAX_HUD_LINES: usize = 16;
pub const MAX_HUD_LINE_CHARS: usize = 200;

/// The frame of `env` as `uint8 (height, width, 3)` with `hud` text lines; sides beyond
/// [`MAX_RENDER_SIDE`] and HUDs beyond [`MAX_HUD_LINES`] x [`MAX_HUD_LINE_CHARS`] are refused.
fn frame<'py>(py: Python<'py>, env: &RustAgentEnv, width: u32, height: u32, hud: &[String]) -> PyResult<Bound<'py, PyAny>> {
    if env.simulation().scenario().is_none() {
        return Err(crate::errors::EpisodeStateError::new_err("call reset before render"));
    }
    if width > MAX_RENDER_SIDE || height > MAX_RENDER_SIDE {
        return Err(crate::errors::ConfigError::new_err(format!(
            "invalid config field `render_width`/`render_height`: must be at most {MAX_RENDER_SIDE}, got {width} x {height}"
        )));
    }
    if hud.len() > MAX_HUD_LINES || hud.iter().any(|l| l.chars().count() > MAX_HUD_LINE_CHARS) {
        return Err(crate::errors::ConfigError::new_err(format!(
            "invalid config field `hud`: at most {MAX_HUD_LINES} lines of at most {MAX_HUD_LINE_CHARS} characters"
        )));
    }
    let (w, h) = (width.max(16), height.max(16));
    let pixels = guarded(|| Ok(render_rgb(env.simulation(), env.last_tv_prediction(), w, h, hud)))?;
    Ok(PyArray1::from_vec(py, pixels).reshape([h as usize, w as usize, 3])?.into_any())
}

fn lock<T>(m: &Mutex<T>) -> PyResult<MutexGuard<'_, T>> {
    m.lock().map_err(|_| crate::errors::EpisodeStateError::new_err("the environment was poisoned by an earlier panic; create a new one"))
}

#[pymethods]
impl AgentEnv {
    /// :param config_json: an ``AgentEnvConfig`` as JSON (missing fields take their defaults).
    /// :param timing: add the MPC drivers' wall-clock ``solve_time_us`` to ``info``.
    #[new]
    #[pyo3(signature = (config_json, timing = false))]
    fn new(config_json: &str, timing: bool) -> PyResult<Self> {
        let config: AgentEnvConfig = parse_config("environment config", config_json)?;
        Ok(Self { inner: Mutex::new(RustAgentEnv::new(config).map_err(to_py)?), timing })
    }

    /// The environment's state as JSON: its config, the episode's scenario, the random generator's
    /// position and the calls since the reset (replayed by :meth:`from_state`).
    fn get_state(&self) -> PyResult<String> {
        serde_json::to_string(&lock(&self.inner)?.snapshot()).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    }

    /// An environment in exactly the state that :meth:`get_state` returned.
    #[staticmethod]
    #[pyo3(signature = (state, timing = false))]
    fn from_state(py: Python<'_>, state: &str, timing: bool) -> PyResult<Self> {
        let snapshot: AgentEnvSnapshot = parse_config("environment state", state)?;
        let env = py.detach(|| guarded(|| RustAgentEnv::restore(&snapshot)))?;
        Ok(Self { inner: Mutex::new(env), timing })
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
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>, scenario: Option<&str>) -> PyResult<Vec<Bound<'py, PyArray1<f32>>>> {
        let scenario = self::scenario(scenario)?;
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let obs = py.detach(|| guarded(|| env.reset(seed, scenario)))?;
        Ok(obs.into_iter().map(|o| array(py, o)).collect())
    }

    /// Applies one normalised action per agent; returns ``(observations, rewards, terminated, info)``.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<[f64; 2]>,
    ) -> PyResult<(Vec<Bound<'py, PyArray1<f32>>>, Vec<f64>, bool, Bound<'py, PyDict>)> {
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step(&actions)))?;
        let obs = step.observations.into_iter().map(|o| array(py, o)).collect();
        Ok((obs, step.rewards, step.terminated, info_dict(py, &step.info, self.timing)?))
    }

    /// Applies one meta-action index per agent (``action="meta"``); returns what :meth:`step` returns.
    fn step_meta<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<usize>,
    ) -> PyResult<(Vec<Bound<'py, PyArray1<f32>>>, Vec<f64>, bool, Bound<'py, PyDict>)> {
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step_meta(&actions)))?;
        let obs = step.observations.into_iter().map(|o| array(py, o)).collect();
        Ok((obs, step.rewards, step.terminated, info_dict(py, &step.info, self.timing)?))
    }

    /// The normalised action a built-in driver would take for a vehicle now.
    fn baseline_action(&mut self, py: Python<'_>, vehicle: &str, driver: &str) -> PyResult<[f64; 2]> {
        let (vehicle, driver) = (role(vehicle)?, driver.parse::<DriverKind>().map_err(to_py)?);
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        py.detach(|| guarded(|| env.baseline_action(vehicle, driver)))
    }

    /// An RGB frame, ``uint8`` of shape ``(height, width, 3)``, with ``hud`` text lines in its top-left
    /// corner.
    #[pyo3(signature = (width = 640, height = 200, hud = Vec::new()))]
    fn render_rgb<'py>(&self, py: Python<'py>, width: u32, height: u32, hud: Vec<String>) -> PyResult<Bound<'py, PyAny>> {
        frame(py, &*lock(&self.inner)?, width, height, &hud)
    }

    /// Evaluation metrics of the current episode so far (JSON), as the baseline evaluation computes them.
    fn episode_metrics(&self) -> PyResult<String> {
        let inner = lock(&self.inner)?;
        let t = inner.trajectory().ok_or_else(|| crate::errors::EpisodeStateError::new_err("call reset first"))?;
        serde_json::to_string(&env::evaluation::EpisodeMetrics::from_trajectory(t)).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    }

    /// Current states ``{"ev_state": [x, y, psi, v], "tv_state": [...], "time_s", "ev_driver", "tv_driver"}``
    /// (the keys of the step infos for the same quantities).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let inner = lock(&self.inner)?;
        let sim = inner.simulation();
        let d = PyDict::new(py);
        d.set_item("ev_state", <[f64; 4]>::from(sim.state(Role::Ev)))?;
        d.set_item("tv_state", <[f64; 4]>::from(sim.state(Role::Tv)))?;
        d.set_item("time_s", sim.time_s())?;
        d.set_item("ev_driver", sim.driver_name(Role::Ev))?;
        d.set_item("tv_driver", sim.driver_name(Role::Tv))?;
        Ok(d)
    }
}

/// Many single-agent environments stepped in Rust threads, with autoreset.
#[pyclass(module = "lanechange_mpc._core")]
pub struct BatchEnv {
    inner: Mutex<BatchAgentEnv>,
    timing: bool,
}

#[pymethods]
impl BatchEnv {
    /// :param autoreset: ``"next_step"`` (Gymnasium) or ``"same_step"`` (stable-baselines3).
    #[new]
    #[pyo3(signature = (config_json, num_envs, autoreset, timing = false))]
    fn new(config_json: &str, num_envs: usize, autoreset: &str, timing: bool) -> PyResult<Self> {
        let config: AgentEnvConfig = parse_config("environment config", config_json)?;
        let mode = match autoreset {
            "next_step" => AutoresetMode::NextStep,
            "same_step" => AutoresetMode::SameStep,
            other => return Err(ConfigError::new_err(format!("invalid autoreset `{other}`"))),
        };
        Ok(Self { inner: Mutex::new(BatchAgentEnv::new(&config, num_envs, mode).map_err(to_py)?), timing })
    }

    #[getter]
    fn num_envs(&self) -> PyResult<usize> {
        Ok(lock(&self.inner)?.num_envs())
    }

    /// Every sub-environment's state as JSON (see ``AgentEnv.get_state``).
    fn get_state(&self) -> PyResult<String> {
        serde_json::to_string(&lock(&self.inner)?.snapshot()).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    }

    /// A batch in exactly the state that :meth:`get_state` returned.
    #[staticmethod]
    #[pyo3(signature = (state, timing = false))]
    fn from_state(py: Python<'_>, state: &str, timing: bool) -> PyResult<Self> {
        let snapshot: BatchSnapshot = parse_config("vector environment state", state)?;
        let batch = py.detach(|| guarded(|| BatchAgentEnv::restore(&snapshot)))?;
        Ok(Self { inner: Mutex::new(batch), timing })
    }

    /// The frame of sub-environment ``index``, ``uint8`` of shape ``(height, width, 3)``, with ``hud``
    /// text lines.
    #[pyo3(signature = (index, width = 640, height = 200, hud = Vec::new()))]
    fn render_rgb<'py>(&self, py: Python<'py>, index: usize, width: u32, height: u32, hud: Vec<String>) -> PyResult<Bound<'py, PyAny>> {
        let inner = lock(&self.inner)?;
        let n = inner.num_envs();
        let env = inner.envs().nth(index).ok_or_else(|| pyo3::exceptions::PyIndexError::new_err(format!("index {index} out of 0..{n}")))?;
        frame(py, env, width, height, &hud)
    }

    /// Observations ``(num_envs, obs_len)``; environment ``i`` draws its scenario from ``seeds[i]`` (one
    /// seed per environment), or continues its own random stream without seeds.
    #[pyo3(signature = (seeds = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Option<Vec<u64>>) -> PyResult<Bound<'py, PyAny>> {
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let obs = py.detach(|| guarded(|| env.reset(seeds.as_deref())))?;
        Ok(PyArray1::from_vec(py, obs).reshape([inner.num_envs(), inner.obs_len()])?.into_any())
    }

    /// ``(observations, rewards, terminated, truncated, final_observations, infos)``; ``infos`` holds the
    /// single environment's keys as arrays over environments (``time_s``, ``step``, ``distance_m``,
    /// ``ellipse_value``, ``collision``, ``ev_off_road``, ``tv_off_road``, ``ev_state``/``tv_state``
    /// ``(n, 4)``, ``ev_input``/``tv_input`` ``(n, 2)``, ``stage_costs`` ``(n,)``, and ``ev_mpc``/``tv_mpc``
    /// as dicts of arrays), plus ``_info`` (False where an environment was reset instead of stepped).
    /// Per-environment dicts would cost more than the step itself at 64 envs.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<BatchStepResult<'py>> {
        let mut inner = lock(&self.inner)?;
        let (n, obs_len) = (inner.num_envs(), inner.obs_len());
        let a = actions.as_array();
        if a.ncols() != 2 || a.nrows() != n {
            return Err(InvalidActionError::new_err(format!("actions must have shape ({n}, 2), got {:?}", a.shape())));
        }
        let actions: Vec<[f64; 2]> = a.rows().into_iter().map(|r| [r[0], r[1]]).collect();
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step(&actions)))?;
        batch_step_result(py, step, n, obs_len, self.timing)
    }

    /// Steps every environment with its meta-action index (``action="meta"``); returns what :meth:`step`
    /// returns.
    #[allow(clippy::type_complexity)]
    fn step_meta<'py>(&mut self, py: Python<'py>, actions: Vec<usize>) -> PyResult<BatchStepResult<'py>> {
        let mut inner = lock(&self.inner)?;
        let (n, obs_len) = (inner.num_envs(), inner.obs_len());
        let env = &mut *inner;
        let step = py.detach(|| guarded(|| env.step_meta(&actions)))?;
        batch_step_result(py, step, n, obs_len, self.timing)
    }
}

/// `(observations, rewards, terminated, truncated, final_observations, infos)` of a batch step.
type BatchStepResult<'py> = (Bound<'py, PyAny>, Vec<f64>, Vec<bool>, Vec<bool>, Vec<Option<Bound<'py, PyArray1<f32>>>>, Bound<'py, PyDict>);

/// A batch step as Python values (see ``BatchEnv.step``).
fn batch_step_result<'py>(py: Python<'py>, step: env::agent::BatchStep, n: usize, obs_len: usize, timing: bool) -> PyResult<BatchStepResult<'py>> {
    let obs = PyArray1::from_vec(py, step.observations).reshape([n, obs_len])?.into_any();
    let finals = step.final_observations.into_iter().map(|o| o.map(|o| array(py, o))).collect();
    let infos = PyDict::new(py);
    let column = |f: fn(&StepInfo) -> f64| step.infos.iter().map(|i| i.as_ref().map_or(0.0, f)).collect::<Vec<f64>>();
    let flag = |f: fn(&StepInfo) -> bool| step.infos.iter().map(|i| i.as_ref().is_some_and(f)).collect::<Vec<bool>>();
    infos.set_item("step", PyArray1::from_vec(py, step.infos.iter().map(|i| i.as_ref().map_or(0, |i| i.record.step as u64)).collect::<Vec<u64>>()))?;
    let rows = |f: &dyn Fn(&StepInfo) -> Vec<f64>, width: usize| -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = step.infos.iter().flat_map(|i| i.as_ref().map_or_else(|| vec![f64::NAN; width], f)).collect();
        Ok(PyArray1::from_vec(py, flat).reshape([n, width])?.into_any())
    };
    infos.set_item("ev_state", rows(&|i| <[f64; 4]>::from(i.record.ev_state).to_vec(), 4)?)?;
    infos.set_item("tv_state", rows(&|i| <[f64; 4]>::from(i.record.tv_state).to_vec(), 4)?)?;
    infos.set_item("ev_input", rows(&|i| <[f64; 2]>::from(i.record.ev_input).to_vec(), 2)?)?;
    infos.set_item("tv_input", rows(&|i| <[f64; 2]>::from(i.record.tv_input).to_vec(), 2)?)?;
    infos.set_item("stage_costs", PyArray1::from_vec(py, column(|i| i.stage_costs.first().copied().unwrap_or(f64::NAN))))?;
    for (key, pick) in [("ev_mpc", (|i: &StepInfo| i.record.ev_mpc) as fn(&StepInfo) -> Option<env::MpcStats>), ("tv_mpc", |i: &StepInfo| i.record.tv_mpc)] {
        let stats: Vec<Option<env::MpcStats>> = step.infos.iter().map(|i| i.as_ref().and_then(pick)).collect();
        if stats.iter().all(Option::is_none) {
            continue;
        }
        let m = PyDict::new(py);
        let status = |s: &Option<env::MpcStats>| s.map_or(String::new(), |s| status_name(s.status));
        m.set_item("status", stats.iter().map(status).collect::<Vec<String>>())?;
        m.set_item("backend", stats.iter().map(|s| s.map_or("", |s| s.backend.name())).collect::<Vec<&str>>())?;
        m.set_item("clarabel_fallbacks", PyArray1::from_vec(py, stats.iter().map(|s| s.map_or(0, |s| s.clarabel_fallbacks)).collect::<Vec<u32>>()))?;
        m.set_item("iterations", PyArray1::from_vec(py, stats.iter().map(|s| s.map_or(0, |s| s.iterations)).collect::<Vec<u32>>()))?;
        m.set_item("max_safety_slack", PyArray1::from_vec(py, stats.iter().map(|s| s.map_or(f64::NAN, |s| s.max_safety_slack)).collect::<Vec<f64>>()))?;
        infos.set_item(key, m)?;
    }
    infos.set_item("distance_m", PyArray1::from_vec(py, column(|i| i.record.rectangle_distance)))?;
    infos.set_item("ellipse_value", PyArray1::from_vec(py, column(|i| i.record.ellipse_value)))?;
    infos.set_item("time_s", PyArray1::from_vec(py, column(|i| i.record.time_s)))?;
    infos.set_item("collision", PyArray1::from_vec(py, flag(|i| i.record.collision)))?;
    infos.set_item("ev_off_road", PyArray1::from_vec(py, flag(|i| i.record.ev_off_road)))?;
    infos.set_item("tv_off_road", PyArray1::from_vec(py, flag(|i| i.record.tv_off_road)))?;
    if timing {
        let solve = |i: &StepInfo| i.record.ev_mpc.or(i.record.tv_mpc).map_or(f64::NAN, |m| m.solve_time_us);
        infos.set_item("solve_time_us", PyArray1::from_vec(py, step.infos.iter().map(|i| i.as_ref().map_or(f64::NAN, solve)).collect::<Vec<f64>>()))?;
    }
    infos.set_item("_info", PyArray1::from_vec(py, step.infos.iter().map(|i| i.is_some()).collect::<Vec<bool>>()))?;
    Ok((obs, step.rewards, step.terminated, step.truncated, finals, infos))
}
