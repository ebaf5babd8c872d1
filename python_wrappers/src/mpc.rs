//! `Mpc`: the paper's MPC as a Python object (do-mpc / acados style): built from a preset or a config,
//! called with a state and an optional TV prediction, returning a solution; batches solved in Rust threads.

use std::sync::{Arc, Mutex};

use controller::{ControlInput, Mpc, MpcConfig, MpcRequest, MpcSolution, MpcState, VehicleState};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::arrays;
use crate::drivers::mpc_config_from_json;
use crate::errors::{lock_waiting, ConfigError};

/// Most problems one `solve_batch` call takes (each keeps a warm-started MPC), which bounds its memory.
pub const MAX_BATCH: usize = 65_536;

/// Problems per rayon task: one solve costs about what handing a task to another thread does, so single
/// problems would spend the batch on hand-offs (docs/benchmarks.md times a batch).
const PROBLEMS_PER_TASK: usize = 16;

fn controller_error(e: controller::ControllerError) -> PyErr {
    ConfigError::new_err(e.to_string())
}

/// A request error in the terms of the Python arguments: the request field renamed to the argument it
/// came from (`tv_positions` is `prediction`), with the batch row (`states[3]`) where there is one.
fn request_error(e: controller::ControllerError, row: Option<usize>) -> PyErr {
    let controller::ControllerError::InvalidRequest { field, reason } = &e else { return controller_error(e) };
    let single = match field.as_str() {
        "tv_positions" => "prediction",
        "alternative_tv_positions" => "alternative_prediction",
        other => other,
    };
    let argument = match (row, single) {
        (None, name) => name.to_owned(),
        (Some(i), "y_ref" | "v_ref") => format!("{single}[{i}]"),
        (Some(i), name) => format!("{name}s[{i}]"),
    };
    ConfigError::new_err(format!("invalid MPC request argument `{argument}`: {reason}"))
}

/// The paper scenario's EV task (middle lane, 20 m/s): the default reference of a solve.
fn paper_ev_reference() -> (f64, f64) {
    let task = env::Scenario::paper().ev_task;
    (env::Road::default().lane_center(task.lane), task.reference_speed)
}

/// An MPC config from a preset name, a dict of fields (as ``sim_config["ev_mpc"]``) or ``None`` (the paper's).
pub fn config_from(py: Python<'_>, config: Option<&Bound<'_, PyAny>>) -> PyResult<MpcConfig> {
    let Some(config) = config else { return Ok(MpcConfig::default()) };
    // The package's conversion: NumPy numbers as Python ones, a NaN or a non-JSON value named by its path.
    let text: String = py.import("lanechange_mpc._config")?.call_method1("config_json", (config,))?.extract()?;
    mpc_config_from_json("MPC config", &text)
}

/// The TV positions for steps `k = 1..N` from `(N, 2)`, or `(N + 1, 2)` whose first row (`k = 0`, the TV
/// now) is dropped.
fn prediction(value: &Bound<'_, PyAny>, n: usize, what: &str) -> PyResult<Vec<[f64; 2]>> {
    let mut rows = arrays::matrix::<2>(value, None, what)?;
    if rows.len() == n + 1 {
        rows.remove(0);
    }
    if rows.len() != n {
        return Err(ConfigError::new_err(format!(
            "`{what}` must have shape ({n}, 2) (steps k = 1..N) or ({}, 2) (k = 0..N), got ({}, 2)",
            n + 1,
            rows.len()
        )));
    }
    Ok(rows)
}

/// One MPC call's request, owned (so batches can be built before the threads start).
struct OwnedRequest {
    state: VehicleState,
    y_ref: f64,
    v_ref: f64,
    tv: Option<Vec<[f64; 2]>>,
    alternative: Option<Vec<[f64; 2]>>,
    points: Option<Vec<[f64; 2]>>,
    previous_input: Option<ControlInput>,
}

impl OwnedRequest {
    fn solve(&self, mpc: &mut Mpc) -> Result<MpcSolution, controller::ControllerError> {
        mpc.solve(&self.request())
    }

    fn request(&self) -> MpcRequest<'_> {
        let mut request = MpcRequest::new(self.state, self.y_ref, self.v_ref);
        if let Some(tv) = &self.tv {
            request = request.with_tv_positions(tv);
        }
        if let Some(alt) = &self.alternative {
            request = request.with_alternative_tv_positions(alt);
        }
        if let Some(points) = &self.points {
            request = request.with_linearization_points(points);
        }
        if let Some(u) = self.previous_input {
            request = request.with_previous_input(u);
        }
        request
    }
}

/// The paper's MPC (eq. 2) as an object: ``Mpc("defensive")`` or ``Mpc({"horizon": 12, ...})``.
///
/// Each :meth:`solve` linearises at the given state, builds the safety half-planes from the given TV
/// prediction and solves the QP warm-started from the previous call (as in closed loop); the result
/// equals the Rust ``controller::Mpc``'s on the same request bit for bit.
#[pyclass(module = "lanechange_mpc._core", name = "Mpc")]
pub struct PyMpc {
    config: MpcConfig,
    single: Mutex<Mpc>,
    /// One MPC per row of :meth:`solve_batch`, so that each row is warm-started from its previous call.
    rows: Mutex<Vec<Mpc>>,
    /// The thread pool of an explicit `threads` count and the process that built it, kept between calls
    /// (a process forked since builds its own: a fork does not copy a pool's threads).
    pool: Mutex<Option<(usize, u32, Arc<rayon::ThreadPool>)>>,
}

#[pymethods]
impl PyMpc {
    /// :param config: a preset name (one of ``mpc_presets()``), a dict of MPC config
    ///     fields (missing ones take the paper's values; errors name the field) or ``None`` (the paper's).
    #[new]
    #[pyo3(signature = (config = None))]
    fn new(py: Python<'_>, config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let config = config_from(py, config)?;
        let single = Mpc::new(config.clone()).map_err(controller_error)?;
        Ok(Self { config, single: Mutex::new(single), rows: Mutex::new(Vec::new()), pool: Mutex::new(None) })
    }

    /// The full config as a dict (every field, defaults filled in; ``dt`` is ``None`` when unset, which
    /// a standalone MPC reads as the paper's 0.2 s: an environment's MPC config taken from
    /// ``default_config()`` at another ``control_period_s`` needs its ``dt`` set to reproduce it).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(&self.config)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        py.import("json")?.call_method1("loads", (text,))
    }

    /// Prediction horizon ``N`` (steps of ``dt`` seconds).
    #[getter]
    fn horizon(&self) -> usize {
        self.config.horizon
    }

    /// Sampling time ``T``, seconds: the config's ``dt``, or the paper's 0.2 where unset.
    #[getter]
    fn dt(&self) -> f64 {
        self.config.sampling_time_s()
    }

    /// Solves one MPC problem.
    ///
    /// :param state: the vehicle's ``(x, y, psi, v)`` (m, m, rad, m/s): coordinates within 1e9 m, ``|psi| <=
    ///     pi`` (wrap it), ``0 <= v <= 1e6`` (a ``ConfigError`` names ``state`` otherwise).
    /// :param prediction: the other vehicle's predicted centre ``(N, 2)`` for steps ``k = 1..N`` (or
    ///     ``(N + 1, 2)`` starting with its position now, which is dropped); ``None``: no safety constraint.
    /// :param y_ref: reference lateral position, metres, within 1e9 m (default: the middle lane's centre,
    ///     7.875).
    /// :param v_ref: reference speed, ``0 ..= 1e6`` m/s (default 20).
    /// :param previous_input: ``(a, delta)`` applied in the last period (for the rate penalties).
    /// :param warm_start: ``False`` forgets the previous call (its plan and active set), as at an
    ///     episode's start.
    /// :param alternative_prediction: a second prediction ``(N, 2)``; the more binding of the two is used
    ///     (the onset hedge).
    /// :param linearization_points: explicit EV linearisation points ``(N, 2)`` for the safety constraint.
    #[pyo3(signature = (state, prediction = None, *, y_ref = None, v_ref = None, previous_input = None, warm_start = true, alternative_prediction = None, linearization_points = None))]
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        py: Python<'_>,
        state: &Bound<'_, PyAny>,
        prediction: Option<&Bound<'_, PyAny>>,
        y_ref: Option<&Bound<'_, PyAny>>,
        v_ref: Option<&Bound<'_, PyAny>>,
        previous_input: Option<&Bound<'_, PyAny>>,
        warm_start: bool,
        alternative_prediction: Option<&Bound<'_, PyAny>>,
        linearization_points: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyMpcSolution> {
        let n = self.config.horizon;
        let (default_y, default_v) = paper_ev_reference();
        let request = OwnedRequest {
            state: VehicleState::from(arrays::fixed::<4>(state, "state")?),
            y_ref: y_ref.map_or(Ok(default_y), |y| arrays::real_scalar(y, "y_ref"))?,
            v_ref: v_ref.map_or(Ok(default_v), |v| arrays::real_scalar(v, "v_ref"))?,
            tv: prediction.map(|p| self::prediction(p, n, "prediction")).transpose()?,
            alternative: alternative_prediction
                .map(|p| self::prediction(p, n, "alternative_prediction"))
                .transpose()?,
            points: linearization_points
                .map(|p| arrays::matrix::<2>(p, Some(n), "linearization_points"))
                .transpose()?,
            previous_input: previous_input
                .map(|u| arrays::fixed::<2>(u, "previous_input").map(ControlInput::from))
                .transpose()?,
        };
        let mut mpc = lock_waiting(py, &self.single, "MPC")?;
        if !warm_start {
            mpc.reset();
        }
        Ok(PyMpcSolution(request.solve(&mut mpc).map_err(|e| request_error(e, None))?))
    }

    /// Solves ``B`` independent problems in Rust threads with the GIL released; row ``i`` is warm-started
    /// from row ``i`` of the previous call (a new batch size starts every row cold).
    ///
    /// :param states: ``(B, 4)``.
    /// :param predictions: ``(B, N, 2)`` (or ``(B, N + 1, 2)``), or ``None`` for no safety constraint.
    /// :param y_ref: one reference lateral position (metres) or ``B`` of them.
    /// :param v_ref: one reference speed (m/s) or ``B`` of them.
    /// :param previous_inputs: ``(B, 2)`` or ``None``.
    /// :param threads: worker threads (default: rayon's pool, one per core).
    #[pyo3(signature = (states, predictions = None, *, y_ref = None, v_ref = None, previous_inputs = None, warm_start = true, threads = None))]
    #[allow(clippy::too_many_arguments)]
    fn solve_batch(
        &self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        predictions: Option<&Bound<'_, PyAny>>,
        y_ref: Option<&Bound<'_, PyAny>>,
        v_ref: Option<&Bound<'_, PyAny>>,
        previous_inputs: Option<&Bound<'_, PyAny>>,
        warm_start: bool,
        threads: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyMpcBatchSolution> {
        let n = self.config.horizon;
        let states = arrays::matrix::<4>(states, None, "states")?;
        let b = states.len();
        if b == 0 || b > MAX_BATCH {
            return Err(ConfigError::new_err(format!("`states` must have 1..={MAX_BATCH} rows, got {b}")));
        }
        let predictions = match predictions {
            None => None,
            Some(p) => {
                let stacked = arrays::stack::<2>(p, b, None, "predictions")?;
                let rows = stacked.first().map_or(0, Vec::len);
                if rows != n && rows != n + 1 {
                    return Err(ConfigError::new_err(format!(
                        "`predictions` must have shape ({b}, {n}, 2) or ({b}, {}, 2), got ({b}, {rows}, 2)",
                        n + 1
                    )));
                }
                Some(
                    stacked
                        .into_iter()
                        .map(|mut p| if p.len() == n + 1 { p.split_off(1) } else { p })
                        .collect::<Vec<_>>(),
                )
            }
        };
        let (default_y, default_v) = paper_ev_reference();
        let y_refs = per_row(y_ref, b, default_y, "y_ref")?;
        let v_refs = per_row(v_ref, b, default_v, "v_ref")?;
        let previous = previous_inputs.map(|u| arrays::matrix::<2>(u, Some(b), "previous_inputs")).transpose()?;
        let mut predictions = predictions.map(Vec::into_iter);
        let requests: Vec<OwnedRequest> = (0..b)
            .map(|i| OwnedRequest {
                state: VehicleState::from(states[i]),
                y_ref: y_refs[i],
                v_ref: v_refs[i],
                tv: predictions.as_mut().and_then(Iterator::next),
                alternative: None,
                points: None,
                previous_input: previous.as_ref().map(|p| ControlInput::from(p[i])),
            })
            .collect();
        let pool = self.pool_for(threads)?;
        // On a rayon worker (a Python predictor inside a parallel evaluation) the default batch stays on
        // this thread, as `Gru.predict_batch`'s does: waiting for its parts there would run other
        // episodes' jobs on this stack while it holds this object's rows.
        let on_a_worker = rayon::current_thread_index().is_some();
        if pool.is_none() && !on_a_worker {
            crate::ensure_thread_pool_for(b, 2 * PROBLEMS_PER_TASK)?;
        }
        // Every row is checked before any is solved: a refused batch changes no row's warm start.
        for (i, request) in requests.iter().enumerate() {
            request.request().validate(&self.config).map_err(|e| request_error(e, Some(i)))?;
        }
        let mut rows = lock_waiting(py, &self.rows, "MPC")?;
        if rows.len() != b {
            *rows =
                (0..b).map(|_| Mpc::new(self.config.clone())).collect::<Result<_, _>>().map_err(controller_error)?;
        } else if !warm_start {
            rows.iter_mut().for_each(Mpc::reset);
        }
        let rows = &mut *rows;
        let on_this_thread = on_a_worker && pool.is_none();
        let mut solve_all = move || -> Result<Vec<MpcSolution>, controller::ControllerError> {
            if on_this_thread {
                return rows.iter_mut().zip(&requests).map(|(mpc, r)| r.solve(mpc)).collect();
            }
            rows.par_iter_mut().with_min_len(PROBLEMS_PER_TASK).zip(&requests).map(|(mpc, r)| r.solve(mpc)).collect()
        };
        let solutions = py.detach(move || match &pool {
            Some(pool) => pool.install(solve_all),
            None => solve_all(),
        });
        Ok(PyMpcBatchSolution(solutions.map_err(controller_error)?))
    }

    /// A copy in the same state (previous plans and warm starts, of the single solve and of every batch
    /// row): it continues bit for bit like this one. The thread pool is not copied.
    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> PyResult<Self> {
        let single = lock_waiting(py, &self.single, "MPC")?.clone();
        let rows = lock_waiting(py, &self.rows, "MPC")?.clone();
        Ok(Self {
            config: self.config.clone(),
            single: Mutex::new(single),
            rows: Mutex::new(rows),
            pool: Mutex::new(None),
        })
    }

    fn __copy__(&self, py: Python<'_>) -> PyResult<Self> {
        self.__deepcopy__(py, &py.None().into_bound(py))
    }

    /// Pickled as its config and state (JSON, exact for floats): unpickled, it continues like this one.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String, String, String))> {
        let single = lock_waiting(py, &self.single, "MPC")?.state();
        let rows: Vec<MpcState> = lock_waiting(py, &self.rows, "MPC")?.iter().map(Mpc::state).collect();
        let text =
            |e: serde_json::Result<String>| e.map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()));
        Ok((
            py.get_type::<Self>().getattr("_from_state")?,
            (
                text(serde_json::to_string(&self.config))?,
                text(serde_json::to_string(&single))?,
                text(serde_json::to_string(&rows))?,
            ),
        ))
    }

    /// The MPC that :meth:`__reduce__` pickled (config, the single solve's state, the batch rows' states).
    #[staticmethod]
    fn _from_state(config: &str, single: &str, rows: &str) -> PyResult<Self> {
        let config = mpc_config_from_json("MPC config", config)?;
        let invalid =
            |what: &str, e: serde_json::Error| ConfigError::new_err(format!("invalid MPC state `{what}`: {e}"));
        let single_state: MpcState = serde_json::from_str(single).map_err(|e| invalid("single", e))?;
        let row_states: Vec<MpcState> = serde_json::from_str(rows).map_err(|e| invalid("rows", e))?;
        let restored = |state: &MpcState| -> PyResult<Mpc> {
            let mut mpc = Mpc::new(config.clone()).map_err(controller_error)?;
            mpc.set_state(state).map_err(controller_error)?;
            Ok(mpc)
        };
        let single = restored(&single_state)?;
        let rows = row_states.iter().map(restored).collect::<PyResult<Vec<_>>>()?;
        Ok(Self { config, single: Mutex::new(single), rows: Mutex::new(rows), pool: Mutex::new(None) })
    }

    fn __repr__(&self) -> String {
        format!(
            "Mpc(horizon={}, dt={}, backend={})",
            self.config.horizon,
            self.config.sampling_time_s(),
            self.config.solver.backend.as_str()
        )
    }
}

impl PyMpc {
    /// The pool of `threads` workers (an int in 1..=1024; any other int, however large, is a
    /// `ConfigError`, a bool or a non-int a `TypeError`, as for `num_envs`), or `None` for rayon's global pool.
    fn pool_for(&self, threads: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
        let Some(requested) = threads else { return Ok(None) };
        let out_of_range = || ConfigError::new_err(format!("`threads` must be in 1..=1024, got {requested}"));
        let not_an_int = || {
            let kind = requested.get_type().name().map_or_else(|_| "?".to_owned(), |n| n.to_string());
            pyo3::exceptions::PyTypeError::new_err(format!("`threads` must be an int, got {kind}"))
        };
        if requested.is_instance_of::<pyo3::types::PyBool>() {
            return Err(not_an_int());
        }
        let threads = match requested.extract::<i64>() {
            Ok(t @ 1..=1024) => t as usize,
            Ok(_) => return Err(out_of_range()),
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(requested.py()) => {
                return Err(out_of_range())
            }
            Err(_) => return Err(not_an_int()),
        };
        let mut cached = lock_waiting(requested.py(), &self.pool, "MPC")?;
        if let Some((count, built_in, pool)) = cached.as_ref() {
            if *count == threads && *built_in == std::process::id() {
                return Ok(Some(pool.clone()));
            }
        }
        let pool = Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?,
        );
        *cached = Some((threads, std::process::id(), pool.clone()));
        Ok(Some(pool))
    }
}

/// One value for every row, or one per row (real numbers, finite; the MPC checks their ranges).
fn per_row(value: Option<&Bound<'_, PyAny>>, b: usize, default: f64, what: &str) -> PyResult<Vec<f64>> {
    let Some(value) = value else { return Ok(vec![default; b]) };
    let scalar = !(value.is_instance_of::<pyo3::types::PyList>() || value.is_instance_of::<pyo3::types::PyTuple>())
        && value.cast::<numpy::PyUntypedArray>().map_or(true, |a| a.ndim() == 0);
    if scalar {
        let v = arrays::real_scalar(value, what)?;
        if !v.is_finite() {
            return Err(ConfigError::new_err(format!("`{what}` must be finite, got {v}")));
        }
        return Ok(vec![v; b]);
    }
    let array = arrays::real(value, what)?;
    let a: numpy::PyArrayLike1<'_, f64, numpy::AllowTypeChange> = array.extract().map_err(|_| {
        ConfigError::new_err(format!("`{what}` must be a number or {b} numbers, got {}", arrays::describe(value)))
    })?;
    let v: Vec<f64> = a.as_array().to_vec();
    if v.len() != b {
        return Err(ConfigError::new_err(format!("`{what}` must be a number or {b} numbers, got {} numbers", v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(ConfigError::new_err(format!("`{what}[{i}]` must be finite, got {}", v[i])));
    }
    Ok(v)
}

/// The result of :meth:`Mpc.solve`.
#[pyclass(module = "lanechange_mpc._core", name = "MpcSolution", frozen)]
pub struct PyMpcSolution(MpcSolution);

#[pymethods]
impl PyMpcSolution {
    /// The input to apply now, ``(a, delta)`` (m/s^2, rad).
    #[getter]
    fn first_input<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector(py, &<[f64; 2]>::from(self.0.first_input()))
    }

    /// Planned inputs ``(N, 2)``.
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::rows(py, &self.0.inputs.iter().map(|&u| <[f64; 2]>::from(u)).collect::<Vec<_>>())
    }

    /// Planned states ``(N + 1, 4)`` of the linearised model, the current state first.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::rows(py, &self.0.states.iter().map(|&s| <[f64; 4]>::from(s)).collect::<Vec<_>>())
    }

    /// Safety slacks ``(N,)`` in ellipse-value units (empty without a prediction).
    #[getter]
    fn safety_slacks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector(py, &self.0.safety_slacks)
    }

    /// The largest safety slack (0 without a prediction).
    #[getter]
    fn max_safety_slack(&self) -> f64 {
        self.0.max_safety_slack()
    }

    /// Soft-bound slacks ``(N, 3)``: how far the planned ``y`` (m), ``psi`` (rad) and ``v`` (m/s) of steps
    /// ``k = 1..N`` lie beyond their soft bounds (0 within them).
    #[getter]
    fn state_bound_slacks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::rows(py, &self.0.state_bound_slacks)
    }

    /// The status word of the QP backend whose plan this is (or of the last failed solve), e.g.
    /// ``"Solved"``; finer than :attr:`status`.
    #[getter]
    fn solver_status(&self) -> &str {
        &self.0.solver_status
    }

    /// EV linearisation points ``(N, 2)`` of the safety constraint (empty without a prediction).
    #[getter]
    fn linearization_points<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::points(py, &self.0.linearization_points)
    }

    /// ``"solved"``, ``"almost_solved"``, ``"fallback_shifted_plan"`` or ``"fallback_braking"``.
    #[getter]
    fn status(&self) -> &'static str {
        self.0.status.as_str()
    }

    /// The QP backend whose plan this is (``"condensed"``, or ``"clarabel"`` when it stood in).
    #[getter]
    fn backend(&self) -> &'static str {
        self.0.backend.as_str()
    }

    /// QP passes of this call that clarabel solved in place of the configured backend.
    #[getter]
    fn clarabel_stand_ins(&self) -> u32 {
        self.0.clarabel_stand_ins
    }

    #[getter]
    fn iterations(&self) -> u32 {
        self.0.iterations
    }

    /// Wall time of the QP data update and solves, microseconds.
    #[getter]
    fn solve_time_us(&self) -> f64 {
        self.0.solve_time_us
    }

    /// The plan's cost (eq. 2a plus penalties); NaN for a fallback plan.
    #[getter]
    fn objective(&self) -> f64 {
        self.0.objective
    }

    fn __repr__(&self) -> String {
        let [a, delta] = <[f64; 2]>::from(self.0.first_input());
        format!(
            "MpcSolution(status={}, first_input=({a:.4}, {delta:.4}), iterations={}, solve_time_us={:.1})",
            self.0.status.as_str(),
            self.0.iterations,
            self.0.solve_time_us
        )
    }
}

/// The results of :meth:`Mpc.solve_batch`, as arrays over the ``B`` problems.
#[pyclass(module = "lanechange_mpc._core", name = "MpcBatchSolution", frozen)]
pub struct PyMpcBatchSolution(Vec<MpcSolution>);

#[pymethods]
impl PyMpcBatchSolution {
    fn __len__(&self) -> usize {
        self.0.len()
    }

    /// ``(B, 2)``.
    #[getter]
    fn first_inputs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::rows(py, &self.0.iter().map(|s| <[f64; 2]>::from(s.first_input())).collect::<Vec<_>>())
    }

    /// ``(B, N, 2)``.
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let blocks: Vec<Vec<[f64; 2]>> = self.0.iter().map(|s| s.inputs.iter().map(|&u| u.into()).collect()).collect();
        arrays::blocks(py, &blocks, self.0.first().map_or(0, |s| s.inputs.len()))
    }

    /// ``(B, N + 1, 4)``.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let blocks: Vec<Vec<[f64; 4]>> = self.0.iter().map(|s| s.states.iter().map(|&x| x.into()).collect()).collect();
        arrays::blocks(py, &blocks, self.0.first().map_or(0, |s| s.states.len()))
    }

    #[getter]
    fn status(&self) -> Vec<&'static str> {
        self.0.iter().map(|s| s.status.as_str()).collect()
    }

    #[getter]
    fn backend(&self) -> Vec<&'static str> {
        self.0.iter().map(|s| s.backend.as_str()).collect()
    }

    #[getter]
    fn iterations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        PyArray1::from_vec(py, self.0.iter().map(|s| s.iterations).collect())
    }

    #[getter]
    fn solve_time_us<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector(py, &self.0.iter().map(|s| s.solve_time_us).collect::<Vec<_>>())
    }

    #[getter]
    fn max_safety_slack<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector(py, &self.0.iter().map(MpcSolution::max_safety_slack).collect::<Vec<_>>())
    }

    /// ``(B, N)``; ``(B, 0)`` without predictions.
    #[getter]
    fn safety_slacks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let width = self.0.first().map_or(0, |s| s.safety_slacks.len());
        let flat: Vec<f64> = self.0.iter().flat_map(|s| s.safety_slacks.iter().copied()).collect();
        numpy::ndarray::Array2::from_shape_vec((self.0.len(), width), flat)
            .expect("every row has as many slacks")
            .into_pyarray(py)
    }

    /// The plans' costs; NaN for fallback plans.
    #[getter]
    fn objective<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector(py, &self.0.iter().map(|s| s.objective).collect::<Vec<_>>())
    }

    #[getter]
    fn clarabel_stand_ins<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        PyArray1::from_vec(py, self.0.iter().map(|s| s.clarabel_stand_ins).collect())
    }

    /// Row ``i`` as a single :class:`MpcSolution`.
    fn __getitem__(&self, i: isize) -> PyResult<PyMpcSolution> {
        let n = self.0.len() as isize;
        let j = if i < 0 { i + n } else { i };
        if !(0..n).contains(&j) {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!("index {i} out of range for {n} solutions")));
        }
        Ok(PyMpcSolution(self.0[j as usize].clone()))
    }
}
