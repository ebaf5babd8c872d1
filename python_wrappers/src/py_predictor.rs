//! A Python object with `predict(request)` as one more `TrajectoryPredictor`: the MPC drivers, the
//! simulation and the evaluation use it exactly like the built-in predictors.

use numpy::ndarray::ArrayView2;
use numpy::{AllowTypeChange, PyArrayLike2, PyArrayLike3, PyUntypedArray, PyUntypedArrayMethods};
use predictor::{PredictionRequest, PredictorError, TrajectoryPredictor};
use pyo3::prelude::*;

use crate::arrays::describe;
use crate::predictors::PyPredictionRequest;

/// A user predictor: any Python object with `predict(request) -> array (steps, 2)`. An environment's
/// drivers call the object they were given ([`on_same_object`](Self::on_same_object)); a clone (a driver
/// simulated ahead by an oracle) and [`own_copy`](Self::own_copy) (an evaluation episode's driver) call a
/// copy of their own, so that neither changes the state the object keeps between calls.
pub struct PyPredictor {
    object: Py<PyAny>,
    /// The object's `name` attribute, else its class name: what errors and results call it.
    name: String,
    /// The object's `needs_true_future` attribute (default false): oracles get the TV's true future.
    needs_true_future: bool,
    /// Why a clone could not copy the object (see `clone_box`): every call then fails with it, rather
    /// than calling the original.
    copy_failure: Option<String>,
}

impl PyPredictor {
    /// Wraps `object`, which must have a callable `predict`.
    pub fn new(object: &Bound<'_, PyAny>) -> PyResult<Self> {
        let class = object.get_type().name().map_or_else(|_| "predictor".to_owned(), |n| n.to_string());
        let callable = object.getattr("predict").map(|p| p.is_callable()).unwrap_or(false);
        if !callable {
            return Err(crate::errors::ConfigError::new_err(format!(
                "a predictor needs a method `predict(request) -> array (steps, 2)`; {class} has none"
            )));
        }
        let name = object.getattr("name").ok().and_then(|n| n.extract::<String>().ok()).unwrap_or(class);
        let needs_true_future =
            object.getattr("needs_true_future").ok().and_then(|v| v.is_truthy().ok()).unwrap_or(false);
        Ok(Self { object: object.clone().unbind(), name, needs_true_future, copy_failure: None })
    }

    /// This predictor on the object a copy of driver `driver` calls (`lanechange_mpc.drivers.copy_predictor`:
    /// a deep copy, or the object itself when it is `shared`): what an evaluation episode drives with, so
    /// that a predictor keeping state between calls starts every episode as given and the episodes'
    /// results do not depend on which thread ran them when.
    pub fn own_copy(&self, driver: &str) -> Result<Self, PredictorError> {
        Python::attach(|py| {
            let copied = py
                .import("lanechange_mpc.drivers")
                .and_then(|drivers| drivers.call_method1("copy_predictor", (self.object.bind(py), driver)))
                .map_err(|e| PredictorError::failed_with(&self.name, e.to_string(), e))?;
            Ok(Self { object: copied.unbind(), ..self.same_object(py) })
        })
    }

    /// This predictor on the same Python object: what an environment's driver calls.
    pub fn on_same_object(&self) -> Self {
        Python::attach(|py| self.same_object(py))
    }

    fn same_object(&self, py: Python<'_>) -> Self {
        Self {
            object: self.object.clone_ref(py),
            name: self.name.clone(),
            needs_true_future: self.needs_true_future,
            copy_failure: self.copy_failure.clone(),
        }
    }

    fn fail(&self, reason: impl Into<String>) -> PredictorError {
        PredictorError::failed(&self.name, reason)
    }

    /// The object's answer to `request`, checked: shape `(steps, 2)`, finite.
    fn answer(&self, py: Python<'_>, request: &PredictionRequest<'_>) -> Result<Vec<[f64; 2]>, PredictorError> {
        let argument = Py::new(py, PyPredictionRequest::from_request(request)).map_err(|e| self.fail(e.to_string()))?;
        let value = self
            .object
            .bind(py)
            .call_method1(pyo3::intern!(py, "predict"), (argument,))
            .map_err(|e| PredictorError::failed_with(&self.name, format!("predict raised {e}"), e))?;
        let expected = || expected_shape("", request);
        let value = self.real_array(py, value, expected)?;
        let array: PyArrayLike2<'_, f64, AllowTypeChange> =
            value.extract().map_err(|_| self.not_an_array(py, &value, expected()))?;
        let view = array.as_array();
        if view.dim() != (request.steps, 2) {
            return Err(self.fail(format!("{}, got shape {:?}", expected(), view.shape())));
        }
        self.finite_rows(view, "")
    }

    /// The object's `predict_batch(requests) -> array (len(requests), steps, 2)`, checked like
    /// [`answer`](Self::answer) row by row, as the answers to driver `driver`'s requests (so of one
    /// `steps` and spacing; a failure is the driver's): what both batched paths, vector steps and
    /// lockstep evaluations, hand their drivers.
    pub fn answer_batch(
        &self,
        py: Python<'_>,
        driver: &str,
        requests: Vec<PyPredictionRequest>,
    ) -> Result<Vec<Vec<[f64; 2]>>, env::EnvError> {
        self.checked_batch(py, requests).map_err(|e| env::EnvError::predictor_failed(driver.to_owned(), &e))
    }

    fn checked_batch(
        &self,
        py: Python<'_>,
        requests: Vec<PyPredictionRequest>,
    ) -> Result<Vec<Vec<[f64; 2]>>, PredictorError> {
        let Some(first) = requests.first().cloned() else { return Ok(Vec::new()) };
        let first = first.as_request();
        let count = requests.len();
        let arguments = requests
            .into_iter()
            .map(|r| Py::new(py, r))
            .collect::<PyResult<Vec<_>>>()
            .map_err(|e| self.fail(e.to_string()))?;
        let value = self
            .object
            .bind(py)
            .call_method1(pyo3::intern!(py, "predict_batch"), (arguments,))
            .map_err(|e| PredictorError::failed_with(&self.name, format!("predict_batch raised {e}"), e))?;
        let expected = || expected_shape(&format!("{count}, "), &first);
        let value = self.real_array(py, value, expected)?;
        let array: PyArrayLike3<'_, f64, AllowTypeChange> =
            value.extract().map_err(|_| self.not_an_array(py, &value, expected()))?;
        let view = array.as_array();
        if view.dim() != (count, first.steps, 2) {
            return Err(self.fail(format!("{}, got shape {:?}", expected(), view.shape())));
        }
        view.outer_iter().enumerate().map(|(i, rows)| self.finite_rows(rows, &format!("request {i}, "))).collect()
    }

    /// `value` as the array to read the answer from, refused if its numbers are not real (complex,
    /// strings, bools), which numpy would turn into floats only by dropping an imaginary part or parsing
    /// text. A non-array is converted here once; one numpy cannot convert, or only to a scalar, and
    /// object arrays are passed on to the conversion to floats, whose error says more.
    fn real_array<'py>(
        &self,
        py: Python<'py>,
        value: Bound<'py, PyAny>,
        expected: impl Fn() -> String,
    ) -> Result<Bound<'py, PyAny>, PredictorError> {
        let array = if value.cast::<PyUntypedArray>().is_ok() {
            value.clone()
        } else {
            match py.import("numpy").and_then(|numpy| numpy.call_method1("asarray", (&value,))) {
                Ok(array) => array,
                Err(_) => return Ok(value),
            }
        };
        let Ok(untyped) = array.cast::<PyUntypedArray>() else { return Ok(value) };
        if untyped.ndim() == 0 {
            return Ok(value);
        }
        match crate::arrays::holds_real_numbers(untyped) {
            true => Ok(array.clone()),
            false => Err(self.fail(format!(
                "{}, got an array of dtype {} (real numbers needed)",
                expected(),
                untyped.dtype()
            ))),
        }
    }

    /// The error for an answer that is no array of the expected shape: what came, and, when numpy cannot
    /// convert it either (a tensor that requires grad), numpy's reason, kept as the error's cause.
    fn not_an_array(&self, py: Python<'_>, value: &Bound<'_, PyAny>, expected: String) -> PredictorError {
        let reason = format!("{expected}, got {}", describe(value));
        match py.import("numpy").and_then(|numpy| numpy.call_method1("asarray", (value, "float64"))) {
            Err(e) => PredictorError::failed_with(&self.name, format!("{reason}, which numpy cannot convert: {e}"), e),
            Ok(_) => self.fail(reason),
        }
    }

    /// `view`'s rows as positions, each coordinate finite and within the MPC's
    /// [`MAX_POSITION_M`](controller::MAX_POSITION_M) (checked here to name the row and the predictor).
    fn finite_rows(&self, view: ArrayView2<'_, f64>, place: &str) -> Result<Vec<[f64; 2]>, PredictorError> {
        let rows: Vec<[f64; 2]> = view.rows().into_iter().map(|r| [r[0], r[1]]).collect();
        match rows.iter().position(|p| !p.iter().all(|c| c.abs() <= controller::MAX_POSITION_M)) {
            Some(k) => Err(self.fail(format!(
                "returned the position {:?} at {place}row {k}; every value must be finite and at most {:e} m in magnitude",
                rows[k],
                controller::MAX_POSITION_M
            ))),
            None => Ok(rows),
        }
    }
}

/// What a predictor must return for `request`, with `leading` dimensions before `(steps, 2)`.
fn expected_shape(leading: &str, request: &PredictionRequest<'_>) -> String {
    format!(
        "expected an array of shape ({leading}{}, 2): [x, y] in metres at {} s, {} s, ... ahead",
        request.steps,
        request.step_dt_s,
        2.0 * request.step_dt_s
    )
}

std::thread_local! {
    static PYTHON_THREAD_STATE_KEPT: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Gives a Rust thread (a rayon worker of the evaluation or a batch) a Python thread state that lives as
/// long as the thread. Without one, each `Python::attach` from a thread Python did not start creates a
/// thread state and destroys it again on release, which costs more than a small predictor's whole call.
/// Only on a thread that does not hold the GIL (the state is then left detached: the GIL stays free).
fn keep_python_thread_state() {
    PYTHON_THREAD_STATE_KEPT.with(|kept| {
        // SAFETY: `PyGILState_Check` only reads this thread's state; `PyGILState_Ensure` then takes the
        // GIL on a thread that does not hold it, and `PyEval_SaveThread` releases it again, keeping the
        // thread state (its gilstate count stays at one, so later attaches never destroy it).
        if !kept.get() && unsafe { pyo3::ffi::PyGILState_Check() } == 0 {
            unsafe {
                pyo3::ffi::PyGILState_Ensure();
                pyo3::ffi::PyEval_SaveThread();
            }
            kept.set(true);
        }
    });
}

impl TrajectoryPredictor for PyPredictor {
    fn name(&self) -> &str {
        &self.name
    }

    fn predict(&mut self, request: &PredictionRequest<'_>) -> Result<Vec<[f64; 2]>, PredictorError> {
        if let Some(failure) = &self.copy_failure {
            return Err(self.fail(failure.clone()));
        }
        request.validate()?;
        keep_python_thread_state();
        Python::attach(|py| self.answer(py, request))
    }

    /// Calls the object's `reset()`, looked up now (an attribute set after the environment was built
    /// counts); none, or `reset = None`, is no reset. Anything else that is not a plain method (a value, a
    /// coroutine function) is an error rather than a reset silently skipped.
    fn reset(&mut self) -> Result<(), PredictorError> {
        keep_python_thread_state();
        Python::attach(|py| {
            let object = self.object.bind(py);
            let reset = match object.getattr_opt(pyo3::intern!(py, "reset")) {
                Ok(Some(reset)) if !reset.is_none() => reset,
                Ok(_) => return Ok(()),
                Err(e) => {
                    return Err(PredictorError::failed_with(&self.name, format!("reading `reset` raised {e}"), e))
                }
            };
            if !reset.is_callable() {
                return Err(
                    self.fail(format!("`reset` must be a method taking no arguments, got {}", describe(&reset)))
                );
            }
            let returned =
                reset.call0().map_err(|e| PredictorError::failed_with(&self.name, format!("reset raised {e}"), e))?;
            if returned.hasattr(pyo3::intern!(py, "__await__")).unwrap_or(false) {
                // Closed, as it will never run (Python would warn that it was never awaited).
                let _ = returned.call_method0(pyo3::intern!(py, "close"));
                return Err(self.fail("reset returned an awaitable (an `async def`?); it must be a plain method"));
            }
            Ok(())
        })
    }

    fn needs_true_future(&self) -> bool {
        self.needs_true_future
    }

    /// A copy for a driver simulated ahead (an oracle's look-ahead): [`own_copy`](Self::own_copy). For an
    /// object that cannot be copied, a predictor whose every call fails saying why: calling the original
    /// would change the state it keeps for the episode.
    fn clone_box(&self) -> Box<dyn TrajectoryPredictor> {
        Box::new(self.own_copy("simulated ahead").unwrap_or_else(|e| Self {
            copy_failure: Some(format!("a driver simulated ahead (an oracle's look-ahead) needs a copy of it: {e}")),
            ..self.on_same_object()
        }))
    }
}
