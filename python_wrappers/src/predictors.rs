//! `PredictionRequest`, `Gru` and `ConstantVelocity`: the Rust predictors and the request they answer,
//! as Python objects (re-exported by `lanechange_mpc.predictors`).

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyArray3};
use predictor::{ConstantVelocity, GruPredictor, LaneLayout, PredictionRequest, PredictorError, TrajectoryPredictor};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::arrays;
use crate::errors::ConfigError;

/// Most positions a request may hold per trajectory (history, ego history, steps): bounds the work of
/// converting one.
pub const MAX_REQUEST_POINTS: usize = 100_000;

/// What a predictor is asked: the TV's observed history and current motion, how many future positions
/// are wanted and how far apart, the road, and the requesting (ego) vehicle's own state and history.
/// The environment builds one per MPC call; tests and users can build their own.
#[pyclass(module = "lanechange_mpc._core", name = "PredictionRequest", frozen)]
#[derive(Debug, Clone)]
pub struct PyPredictionRequest {
    history: Vec<[f64; 2]>,
    history_dt_s: f64,
    heading: f64,
    speed: f64,
    steps: usize,
    step_dt_s: f64,
    lanes: Option<LaneLayout>,
    ego_state: Option<[f64; 4]>,
    ego_history: Vec<[f64; 2]>,
    true_future: Option<Vec<[f64; 2]>>,
}

impl PyPredictionRequest {
    pub fn from_request(r: &PredictionRequest<'_>) -> Self {
        Self {
            history: r.history.to_vec(),
            history_dt_s: r.history_dt_s,
            heading: r.heading,
            speed: r.speed,
            steps: r.steps,
            step_dt_s: r.step_dt_s,
            lanes: r.lanes,
            ego_state: r.ego_state,
            ego_history: r.ego_history.to_vec(),
            true_future: r.true_future.map(<[_]>::to_vec),
        }
    }

    pub fn as_request(&self) -> PredictionRequest<'_> {
        PredictionRequest {
            history: &self.history,
            history_dt_s: self.history_dt_s,
            heading: self.heading,
            speed: self.speed,
            steps: self.steps,
            step_dt_s: self.step_dt_s,
            true_future: self.true_future.as_deref(),
            lanes: self.lanes,
            ego_state: self.ego_state,
            ego_history: &self.ego_history,
        }
    }
}

/// `(lane_count, lane_width_m)` of the paper's road, a request's default.
fn paper_lanes() -> (usize, f64) {
    let l = LaneLayout::default();
    (l.lane_count, l.lane_width)
}

#[pymethods]
impl PyPredictionRequest {
    /// :param history: the TV's observed positions ``(M, 2)`` (x, y in metres), oldest first, the last
    ///     one current.
    /// :param heading: the TV's heading now, radians.
    /// :param speed: the TV's speed now, metres per second.
    /// :param steps: future positions wanted (default: the MPC horizon, 10).
    /// :param step_dt_s: their spacing, seconds (default: the MPC step, 0.2).
    /// :param history_dt_s: the spacing of ``history``, seconds (default 0.1).
    /// :param lanes: ``(lane_count, lane_width_m)`` of the road, or ``None`` if unknown (default: the
    ///     paper's 3 lanes of 5.25 m).
    /// :param ego_state: the requesting vehicle's ``(x, y, psi, v)``, or ``None``.
    /// :param ego_history: its recent positions ``(M, 2)``, spaced like ``history``.
    /// :param true_future: the TV's true positions at the wanted steps ``(steps, 2)`` (oracles only).
    #[new]
    #[pyo3(signature = (history, heading, speed, *, steps = None, step_dt_s = None, history_dt_s = None, lanes = Some(paper_lanes()), ego_state = None, ego_history = None, true_future = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        history: &Bound<'_, PyAny>,
        heading: f64,
        speed: f64,
        steps: Option<usize>,
        step_dt_s: Option<f64>,
        history_dt_s: Option<f64>,
        lanes: Option<(usize, f64)>,
        ego_state: Option<&Bound<'_, PyAny>>,
        ego_history: Option<&Bound<'_, PyAny>>,
        true_future: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let mpc = controller::MpcConfig::default();
        let steps = steps.unwrap_or(mpc.horizon);
        if steps == 0 || steps > MAX_REQUEST_POINTS {
            return Err(ConfigError::new_err(format!("`steps` must be in 1..={MAX_REQUEST_POINTS}, got {steps}")));
        }
        let history = arrays::matrix::<2>(history, None, "history")?;
        let ego_history =
            ego_history.map(|h| arrays::matrix::<2>(h, None, "ego_history")).transpose()?.unwrap_or_default();
        if history.len() > MAX_REQUEST_POINTS || ego_history.len() > MAX_REQUEST_POINTS {
            return Err(ConfigError::new_err(format!("histories hold at most {MAX_REQUEST_POINTS} positions")));
        }
        let request = Self {
            history,
            history_dt_s: history_dt_s.unwrap_or(env::SimConfig::default().history_dt_s),
            heading,
            speed,
            steps,
            step_dt_s: step_dt_s.unwrap_or(mpc.sampling_time_s()),
            lanes: lanes.map(|(lane_count, lane_width)| LaneLayout { lane_count, lane_width }),
            ego_state: ego_state.map(|s| arrays::fixed::<4>(s, "ego_state")).transpose()?,
            ego_history,
            true_future: true_future.map(|f| arrays::matrix::<2>(f, Some(steps), "true_future")).transpose()?,
        };
        request.as_request().validate().map_err(|e| ConfigError::new_err(e.to_string()))?;
        Ok(request)
    }

    /// The TV's observed positions ``(M, 2)``, metres, oldest first; the last row is its position now.
    #[getter]
    fn history<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::points(py, &self.history)
    }

    /// Spacing of ``history`` (and ``ego_history``), seconds.
    #[getter]
    fn history_dt_s(&self) -> f64 {
        self.history_dt_s
    }

    /// The TV's position now ``(2,)``, metres (the last history row).
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector(py, self.history.last().map_or(&[][..], |p| &p[..]))
    }

    /// The TV's heading now, radians.
    #[getter]
    fn heading(&self) -> f64 {
        self.heading
    }

    /// The TV's speed now, metres per second.
    #[getter]
    fn speed(&self) -> f64 {
        self.speed
    }

    /// Number of future positions wanted (rows of the answer).
    #[getter]
    fn steps(&self) -> usize {
        self.steps
    }

    /// Spacing of the wanted positions, seconds: row ``k`` (from 0) is ``(k + 1) * step_dt_s`` ahead.
    #[getter]
    fn step_dt_s(&self) -> f64 {
        self.step_dt_s
    }

    /// ``(lane_count, lane_width_m)`` of the road, or ``None`` when unknown.
    #[getter]
    fn lanes(&self) -> Option<(usize, f64)> {
        self.lanes.map(|l| (l.lane_count, l.lane_width))
    }

    /// Lateral positions of the lane centres ``(lane_count,)``, metres (empty when the road is unknown).
    #[getter]
    fn lane_centers<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let centres: Vec<f64> =
            self.lanes.map_or_else(Vec::new, |l| (0..l.lane_count).map(|i| l.lane_center(i)).collect());
        arrays::vector(py, &centres)
    }

    /// The requesting vehicle's state ``(x, y, psi, v)`` (m, m, rad, m/s), or ``None``.
    #[getter]
    fn ego_state<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.ego_state.as_ref().map(|s| arrays::vector(py, s))
    }

    /// The requesting vehicle's recent positions ``(M, 2)``, spaced like ``history`` (``(0, 2)`` if unknown).
    #[getter]
    fn ego_history<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::points(py, &self.ego_history)
    }

    /// The TV's true positions at the wanted steps ``(steps, 2)``, only for predictors that set
    /// ``needs_true_future = True`` (oracles); else ``None``.
    #[getter]
    fn true_future<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        self.true_future.as_deref().map(|f| arrays::points(py, f))
    }

    fn __repr__(&self) -> String {
        let [x, y] = self.history.last().copied().unwrap_or([f64::NAN; 2]);
        format!(
            "PredictionRequest(position=({x:.3}, {y:.3}), heading={:.4}, speed={:.3}, history={}x{} s, steps={}x{} s, ego={})",
            self.heading,
            self.speed,
            self.history.len(),
            self.history_dt_s,
            self.steps,
            self.step_dt_s,
            if self.ego_state.is_some() { "known" } else { "unknown" }
        )
    }
}

fn predictor_error(e: PredictorError) -> PyErr {
    ConfigError::new_err(e.to_string())
}

/// One built-in predictor's answers to `requests` as `(B, steps, 2)`; every request must want the same
/// number of steps.
fn batch_answer<'py>(
    py: Python<'py>,
    requests: &[PyRef<'py, PyPredictionRequest>],
    answers: Vec<Vec<[f64; 2]>>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let steps = requests.first().map_or(0, |r| r.steps);
    Ok(arrays::blocks(py, &answers, steps))
}

fn same_steps(requests: &[PyRef<'_, PyPredictionRequest>]) -> PyResult<()> {
    match requests.first() {
        Some(first) if requests.iter().any(|r| r.steps != first.steps) => {
            Err(ConfigError::new_err("predict_batch needs requests that want the same number of steps"))
        }
        _ => Ok(()),
    }
}

/// The paper's GRU predictor (pure-Rust inference): the shipped model, or one loaded from a safetensors
/// file (PyTorch's ``nn.GRU`` layout).
#[pyclass(module = "lanechange_mpc._core", name = "Gru", frozen)]
pub struct PyGru {
    inner: GruPredictor,
    /// Where the model came from (``None``: the shipped one), for pickling.
    path: Option<PathBuf>,
}

#[pymethods]
impl PyGru {
    /// The model that ships with the package (the one ``gru_mpc`` uses).
    #[staticmethod]
    fn shipped() -> Self {
        Self { inner: GruPredictor::shipped(), path: None }
    }

    /// A model from a safetensors file; a corrupt or mismatched file raises ``ConfigError``.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let inner = GruPredictor::load(&path).map_err(predictor_error)?;
        Ok(Self { inner, path: Some(path) })
    }

    /// ``"gru"``: the MPC driver built on it is ``gru_mpc``.
    #[getter]
    fn name(&self) -> &str {
        "gru"
    }

    /// History points the network reads, and their spacing in seconds.
    #[getter]
    fn history_len(&self) -> usize {
        self.inner.config().history_len
    }

    #[getter]
    fn history_dt_s(&self) -> f64 {
        self.inner.config().dt_s
    }

    /// The TV's positions ``(steps, 2)`` at ``step_dt_s, 2 step_dt_s, ...`` ahead, metres.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        request: PyRef<'py, PyPredictionRequest>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let answer = self.inner.predict_requests(&[request.as_request()]).map_err(predictor_error)?;
        Ok(arrays::points(py, &answer[0]))
    }

    /// :meth:`predict` of every request ``(B, steps, 2)``, the network run once for requests on the same
    /// road (with the GIL released).
    fn predict_batch<'py>(
        &self,
        py: Python<'py>,
        requests: Vec<PyRef<'py, PyPredictionRequest>>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        same_steps(&requests)?;
        let owned: Vec<PyPredictionRequest> = requests.iter().map(|r| (**r).clone()).collect();
        // On a rayon worker (a Python predictor inside a parallel evaluation) the batch stays on this
        // thread: waiting for its parts there would run other episodes' jobs, and their Python
        // predictors, on this stack, under whatever locks the caller holds.
        let on_a_worker = rayon::current_thread_index().is_some();
        if !on_a_worker {
            crate::ensure_thread_pool_for(owned.len(), predictor::POOL_SPLIT_MIN_PREDICTIONS)?;
        }
        let answers = py.detach(|| {
            let requests = owned.iter().map(PyPredictionRequest::as_request).collect::<Vec<_>>();
            if on_a_worker {
                self.inner.predict_requests_on_this_thread(&requests)
            } else {
                self.inner.predict_requests(&requests)
            }
        });
        batch_answer(py, &requests, answers.map_err(predictor_error)?)
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let class = py.get_type::<Self>();
        Ok(match &self.path {
            None => (class.getattr("shipped")?, PyTuple::empty(py)),
            Some(path) => (class.getattr("load")?, PyTuple::new(py, [path.clone()])?),
        })
    }

    fn __repr__(&self) -> String {
        match &self.path {
            None => "Gru.shipped()".into(),
            Some(p) => format!("Gru.load({p:?})"),
        }
    }
}

/// The conventional constant-velocity prediction: ``(x + k T v cos psi, y + k T v sin psi)``.
#[pyclass(module = "lanechange_mpc._core", name = "ConstantVelocity", frozen)]
pub struct PyConstantVelocity;

#[pymethods]
impl PyConstantVelocity {
    #[new]
    fn new() -> Self {
        Self
    }

    /// ``"cv"``: the MPC driver built on it is ``cv_mpc``.
    #[getter]
    fn name(&self) -> &str {
        "cv"
    }

    fn predict<'py>(
        &self,
        py: Python<'py>,
        request: PyRef<'py, PyPredictionRequest>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let answer = ConstantVelocity.predict(&request.as_request()).map_err(predictor_error)?;
        Ok(arrays::points(py, &answer))
    }

    fn predict_batch<'py>(
        &self,
        py: Python<'py>,
        requests: Vec<PyRef<'py, PyPredictionRequest>>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        same_steps(&requests)?;
        let answers = requests.iter().map(|r| ConstantVelocity.predict(&r.as_request())).collect::<Result<Vec<_>, _>>();
        batch_answer(py, &requests, answers.map_err(predictor_error)?)
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> (Bound<'py, PyAny>, Bound<'py, PyTuple>) {
        (py.get_type::<Self>().into_any(), PyTuple::empty(py))
    }

    fn __repr__(&self) -> &str {
        "ConstantVelocity()"
    }
}
