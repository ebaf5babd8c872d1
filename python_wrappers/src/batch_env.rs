//! `BatchEnv`: many single-agent environments stepped in Rust threads, behind the vector and SB3 forms.

use std::sync::Mutex;

use env::agent::{AgentEnvConfig, AutoresetMode, BatchAgentEnv, BatchSnapshot, SnapshotKind};
use env::DriverRegistry;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::drivers::{check_copyable, clone_specs, registry, DriverSpec, PredictorObjects};
use crate::errors::{guarded, lock, parse_config, to_py, ConfigError, InvalidActionError};
use crate::frames::frame;
use crate::infos::{batch_step_result, BatchStepResult, InfoOptions};
use crate::predictors::PyPredictionRequest;
use crate::py_predictor::PyPredictor;
use crate::snapshots::{config_difference, read_snapshot, reduced, state_bytes, state_json, Reduced};

/// Many single-agent environments stepped in Rust threads, with autoreset.
#[pyclass(module = "lanechange_mpc._core")]
pub struct BatchEnv {
    inner: Mutex<BatchAgentEnv>,
    timing: bool,
    /// The specs each sub-environment's registry was built from (one list per sub-environment, or none),
    /// so that a pickled copy can rebuild them.
    drivers: Vec<Vec<DriverSpec>>,
}

#[pymethods]
impl BatchEnv {
    /// :param autoreset: ``"next_step"`` (Gymnasium) or ``"same_step"`` (stable-baselines3).
    /// :param drivers: one list per sub-environment, each as for ``AgentEnv`` (so that each can have its
    /// own predictor objects), or an empty list.
    #[new]
    #[pyo3(signature = (config_json, num_envs, autoreset, timing = false, drivers = Vec::new()))]
    fn new(
        py: Python<'_>,
        config_json: &str,
        num_envs: usize,
        autoreset: &str,
        timing: bool,
        drivers: Vec<Vec<DriverSpec>>,
    ) -> PyResult<Self> {
        let config: AgentEnvConfig = parse_config("environment config", config_json)?;
        // Named as serde names it, like every enum that crosses into Python.
        let mode: AutoresetMode =
            serde_json::from_value(serde_json::Value::String(autoreset.to_owned())).map_err(|_| {
                ConfigError::new_err(format!(
                    "invalid autoreset `{autoreset}`: expected \"next_step\" or \"same_step\""
                ))
            })?;
        let registries = registries(py, &drivers)?;
        Ok(Self {
            inner: Mutex::new(guarded(|| BatchAgentEnv::new(&config, num_envs, mode, &registries))?),
            timing,
            drivers,
        })
    }

    /// A copy of every sub-environment in the same state, without replay (see ``AgentEnv.copy``).
    #[pyo3(signature = (timing = None))]
    fn copy(&self, py: Python<'_>, timing: Option<bool>) -> PyResult<Self> {
        check_copyable(self.drivers.iter().any(|specs| !specs.is_empty()))?;
        let batch = lock(&self.inner)?.clone();
        let timing = timing.unwrap_or(self.timing);
        Ok(Self { inner: Mutex::new(batch), timing, drivers: clone_spec_lists(py, &self.drivers) })
    }

    /// The first difference of ``other`` from this batch (``num_envs``, ``autoreset`` or the dotted path
    /// of a config field; ``None`` if there is none): ``set_state`` refuses a snapshot of another batch.
    fn config_difference(&self, other: &Self) -> PyResult<Option<String>> {
        if std::ptr::eq(self, other) {
            return Ok(None);
        }
        let (mine, theirs) = (lock(&self.inner)?, lock(&other.inner)?);
        if mine.num_envs() != theirs.num_envs() {
            return Ok(Some("num_envs".to_owned()));
        }
        if mine.mode() != theirs.mode() {
            return Ok(Some("autoreset".to_owned()));
        }
        Ok(config_difference(mine.config(), theirs.config()))
    }

    /// Pickled as its full-state snapshot in binary form (see :meth:`get_state_bytes`).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py, Vec<Vec<DriverSpec>>>> {
        let drivers = clone_spec_lists(py, &self.drivers);
        reduced(&py.get_type::<Self>(), lock(&self.inner)?.snapshot().to_bytes(), self.timing, drivers)
    }

    /// ``(low, high, names)`` of one sub-environment's observation entries (see ``AgentEnv.obs_spec``).
    fn obs_spec(&self) -> PyResult<(Vec<f32>, Vec<f32>, Vec<String>)> {
        let inner = lock(&self.inner)?;
        let layout = inner
            .envs()
            .next()
            .map(|e| e.layout())
            .ok_or_else(|| ConfigError::new_err("a batch has at least one environment"))?;
        let (lo, hi) = layout.bounds();
        Ok((lo, hi, layout.names()))
    }

    #[getter]
    fn num_envs(&self) -> PyResult<usize> {
        Ok(lock(&self.inner)?.num_envs())
    }

    /// Every sub-environment's state as JSON (see ``AgentEnv.get_state``).
    fn get_state(&self) -> PyResult<String> {
        state_json(&lock(&self.inner)?.snapshot())
    }

    /// Every sub-environment's state in binary form (see ``AgentEnv.get_state_bytes``).
    fn get_state_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        state_bytes(py, lock(&self.inner)?.snapshot().to_bytes())
    }

    /// A batch in exactly the state that :meth:`get_state` or :meth:`get_state_bytes` returned.
    #[staticmethod]
    #[pyo3(signature = (state, timing = false, drivers = Vec::new()))]
    fn from_state(
        py: Python<'_>,
        state: &Bound<'_, PyAny>,
        timing: bool,
        drivers: Vec<Vec<DriverSpec>>,
    ) -> PyResult<Self> {
        let snapshot =
            read_snapshot(SnapshotKind::Batch, "vector environment state", state, BatchSnapshot::from_bytes)?;
        let registries = registries(py, &drivers)?;
        let batch = py.detach(|| guarded(|| BatchAgentEnv::restore(&snapshot, &registries)))?;
        Ok(Self { inner: Mutex::new(batch), timing, drivers })
    }

    /// The frame of sub-environment ``index``, ``uint8`` of shape ``(height, width, 3)``, with ``hud``
    /// text lines.
    #[pyo3(signature = (index, width, height, hud = Vec::new()))]
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        width: u32,
        height: u32,
        hud: Vec<String>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let inner = lock(&self.inner)?;
        frame(py, sub_env(&inner, index)?, width, height, &hud)
    }

    /// The states, time, step count and drivers (see ``AgentEnv.vehicle_states``) of the sub-environments
    /// ``indices``, one dict each, in one call (SB3's ``reset_infos`` of the environments a step reset).
    fn vehicle_states<'py>(
        &self,
        py: Python<'py>,
        indices: Vec<usize>,
    ) -> PyResult<Vec<Bound<'py, pyo3::types::PyDict>>> {
        let inner = lock(&self.inner)?;
        indices.iter().map(|&i| crate::agent_env::vehicle_states_dict(py, sub_env(&inner, i)?.simulation())).collect()
    }

    /// Observations ``(num_envs, obs_len)``; environment ``i`` draws its scenario from ``seeds[i]`` (one
    /// seed per environment), or continues its own random stream without seeds.
    #[pyo3(signature = (seeds = None))]
    fn reset<'py>(&self, py: Python<'py>, seeds: Option<Vec<u64>>) -> PyResult<Bound<'py, PyAny>> {
        let mut inner = lock(&self.inner)?;
        let env = &mut *inner;
        let obs = py.detach(|| guarded(|| env.reset(seeds.as_deref())))?;
        Ok(PyArray1::from_vec(py, obs).reshape([inner.num_envs(), inner.obs_len()])?.into_any())
    }

    /// Every sub-environment's reset info (``vehicle_states``) in Gymnasium's vector layout, ``_key`` masks
    /// included: what the vector form's ``reset`` returns, and its autoreset steps hold for the
    /// sub-environments they reset.
    fn reset_infos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        crate::infos::vector_reset_infos(py, &*lock(&self.inner)?)
    }

    /// ``(observations, rewards, terminated, truncated, infos)``, the infos in the layout of the autoreset
    /// mode's ecosystem: Gymnasium's dict of arrays over the environments (the single environment's keys;
    /// ``ev_state``/``tv_state`` ``(n, 4)``, ``ev_input``/``tv_input`` ``(n, 2)``, ``ev_mpc``/``tv_mpc`` dicts
    /// of arrays, names as object arrays) with a ``_key`` mask beside each (False where an environment was
    /// reset instead of stepped), or SB3's list of dicts with ``TimeLimit.truncated`` and
    /// ``terminal_observation``. The config's ``info = "minimal"`` keeps only the outcome flags.
    /// ``batched = (predictor, driver)``: once the actions are checked, the prediction requests of the
    /// driven vehicles' drivers named ``driver`` are answered in one ``predictor.predict_batch(requests)``
    /// call, whose rows replace their ``predict`` calls in this step.
    #[allow(clippy::type_complexity)]
    #[pyo3(signature = (actions, batched = None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
        batched: Option<(Bound<'py, PyAny>, String)>,
    ) -> PyResult<BatchStepResult<'py>> {
        let actions: Vec<[f64; 2]> = {
            let inner = lock(&self.inner)?;
            let (n, a) = (inner.num_envs(), actions.as_array());
            if a.ncols() != 2 || a.nrows() != n {
                return Err(InvalidActionError::new_err(format!(
                    "actions must have shape ({n}, 2), got {:?}",
                    a.shape()
                )));
            }
            let actions = a.rows().into_iter().map(|r| [r[0], r[1]]).collect::<Vec<_>>();
            // A batched call comes first, so bad actions must be found before it (the step checks them too).
            if batched.is_some() {
                inner.check_actions(&actions).map_err(to_py)?;
            }
            actions
        };
        self.supply_predictions(py, batched)?;
        let mut inner = lock(&self.inner)?;
        let options = self.info_options(&inner);
        let env = &mut *inner;
        py.detach(|| guarded(|| env.step(&actions).map(drop)))?;
        batch_step_result(py, &inner, options)
    }

    /// Steps every environment with its meta-action index (``action="meta"``); returns what :meth:`step`
    /// returns, and takes ``batched`` as it does.
    #[allow(clippy::type_complexity)]
    #[pyo3(signature = (actions, batched = None))]
    fn step_meta<'py>(
        &self,
        py: Python<'py>,
        actions: Vec<usize>,
        batched: Option<(Bound<'py, PyAny>, String)>,
    ) -> PyResult<BatchStepResult<'py>> {
        if batched.is_some() {
            lock(&self.inner)?.check_meta_actions(&actions).map_err(to_py)?;
        }
        self.supply_predictions(py, batched)?;
        let mut inner = lock(&self.inner)?;
        let options = self.info_options(&inner);
        let env = &mut *inner;
        py.detach(|| guarded(|| env.step_meta(&actions).map(drop)))?;
        batch_step_result(py, &inner, options)
    }
}

impl BatchEnv {
    /// With `batched = (predictor, driver)`: answers the prediction requests that the driven vehicles'
    /// drivers named `driver` (on `predictor`) will make at the next step in one call of
    /// `predictor.predict_batch(requests) -> array (len(requests), steps, 2)`, and hands each its row, so
    /// that the step calls no `predict`. Returns how many requests were answered (sub-environments about
    /// to autoreset make none). A wrong answer is a `DriverError` naming `driver`, and nothing is handed
    /// over.
    fn supply_predictions(&self, py: Python<'_>, batched: Option<(Bound<'_, PyAny>, String)>) -> PyResult<usize> {
        let Some((predictor, driver)) = batched else { return Ok(0) };
        let predictor = PyPredictor::new(&predictor)?;
        // Owned requests: the environment is not held while the predictor runs (it may look at it).
        let (indices, requests): (Vec<usize>, Vec<PyPredictionRequest>) = lock(&self.inner)?
            .prediction_requests(&driver)
            .enumerate()
            .filter_map(|(i, r)| Some((i, PyPredictionRequest::from_request(&r?))))
            .unzip();
        let answers = predictor.answer_batch(py, &driver, requests).map_err(to_py)?;
        let mut inner = lock(&self.inner)?;
        for (&i, positions) in indices.iter().zip(answers) {
            inner.supply_prediction(i, positions).map_err(to_py)?;
        }
        Ok(indices.len())
    }

    fn info_options(&self, batch: &BatchAgentEnv) -> InfoOptions {
        InfoOptions::of(batch.config(), self.timing)
    }
}

/// Sub-environment `index` of `batch`, or an `IndexError` naming the valid range.
fn sub_env(batch: &BatchAgentEnv, index: usize) -> PyResult<&env::agent::AgentEnv> {
    let n = batch.num_envs();
    batch
        .envs()
        .nth(index)
        .ok_or_else(|| pyo3::exceptions::PyIndexError::new_err(format!("index {index} out of 0..{n}")))
}

/// One registry per list of `drivers` (one list per sub-environment), or one empty registry for none.
fn registries(py: Python<'_>, drivers: &[Vec<DriverSpec>]) -> PyResult<Vec<DriverRegistry>> {
    if drivers.is_empty() {
        return Ok(vec![DriverRegistry::new()]);
    }
    drivers.iter().map(|specs| registry(py, specs, PredictorObjects::Given)).collect()
}

/// Copies of each sub-environment's specs (see [`clone_specs`]).
fn clone_spec_lists(py: Python<'_>, drivers: &[Vec<DriverSpec>]) -> Vec<Vec<DriverSpec>> {
    drivers.iter().map(|specs| clone_specs(py, specs)).collect()
}
