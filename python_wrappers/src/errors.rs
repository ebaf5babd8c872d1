//! Rust errors as Python exceptions, variant by variant; bad input is a `ValueError` subclass.

use env::EnvError;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use std::sync::{Mutex, MutexGuard, TryLockError};

use pyo3::PyResult;
use pyo3::{PyErr, Python};

create_exception!(
    lanechange_mpc._core,
    ConfigError,
    PyValueError,
    "An invalid configuration value; the message names the field."
);
create_exception!(
    lanechange_mpc._core,
    InvalidActionError,
    PyValueError,
    "An action that cannot be applied (NaN, wrong shape)."
);
create_exception!(
    lanechange_mpc._core,
    EpisodeStateError,
    PyRuntimeError,
    "`step` before `reset`, after the episode ended, on a closed environment, or on a vector environment whose last step failed."
);
create_exception!(
    lanechange_mpc._core,
    DriverError,
    PyRuntimeError,
    "A vehicle's driver failed (e.g. an oracle without a future)."
);
create_exception!(
    lanechange_mpc._core,
    InternalError,
    PyRuntimeError,
    "A bug in the Rust core (a caught panic); reset the environment."
);

/// A thread-pool error as Python sees it: an invalid setting is a `ConfigError`, parallel work in a
/// process forked after the pool was built an `EpisodeStateError`.
pub fn pool_error(e: env::threads::PoolError) -> PyErr {
    match e {
        env::threads::PoolError::InvalidSetting { .. } => ConfigError::new_err(e.to_string()),
        env::threads::PoolError::Forked { .. } => EpisodeStateError::new_err(format!(
            "{e}. In Python the first parallel work is a vector environment of {} or more sub-environments, an \
             evaluation, a GRU batch or an `Mpc.solve_batch` large enough to split, or `pinned_cpus()`; \
             multiprocessing's \"spawn\" or \"forkserver\" start new processes",
            env::threads::POOL_MIN_ENVS
        )),
    }
}

pub fn to_py(e: EnvError) -> PyErr {
    let message = e.to_string();
    match e {
        EnvError::Config { .. } => ConfigError::new_err(message),
        EnvError::InvalidAction { .. } => InvalidActionError::new_err(message),
        EnvError::State(_) => EpisodeStateError::new_err(message),
        EnvError::ThreadPool(e) => pool_error(e),
        EnvError::Driver { origin, .. } => match origin.as_ref().and_then(|o| o.0.downcast_ref::<PyErr>()) {
            Some(raised) => Python::attach(|py| {
                let raised = raised.clone_ref(py);
                // Ctrl-C (or `sys.exit`) inside a predictor stops the caller as it would anywhere else;
                // any other exception is the cause of the driver's failure, its traceback kept.
                if !raised.is_instance_of::<PyException>(py) {
                    return raised;
                }
                let error = DriverError::new_err(message);
                error.set_cause(py, Some(raised));
                error
            }),
            None => DriverError::new_err(message),
        },
    }
}

/// Parses JSON config text, naming the path of a bad field. The text is this module's rendering of a
/// Python value, so the parser's line and column would point into text the user never saw: left out.
pub fn parse_config<T: serde::de::DeserializeOwned>(what: &str, text: &str) -> Result<T, PyErr> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let inner = e.inner();
        let mut message = inner.to_string();
        if inner.line() > 0 {
            if let Some(position) = message.rfind(" at line ") {
                message.truncate(position);
            }
        }
        ConfigError::new_err(format!("invalid {what} field `{}`: {}", e.path(), env::plain_parse_error(&message)))
    })?;
    de.end().map_err(|_| ConfigError::new_err(format!("invalid {what}: text after its JSON value")))?;
    Ok(value)
}

/// [`parse_config`] for large documents (state snapshots): parsed without tracking the path, which costs
/// several times the parse itself, and parsed again with it only to name the field of an error.
pub fn parse_large<T: serde::de::DeserializeOwned>(what: &str, text: &str) -> Result<T, PyErr> {
    serde_json::from_str(text).or_else(|_| parse_config(what, text))
}

/// Runs Rust work so that a panic (a bug) arrives as `InternalError` instead of pyo3's `PanicException`
/// (a `BaseException` that `except Exception` misses). The environment's lock is held outside, so it is
/// not poisoned; the episode should be reset.
pub fn guarded<T>(work: impl FnOnce() -> Result<T, env::EnvError>) -> PyResult<T> {
    catch_panics(|| work().map_err(to_py))
}

/// [`guarded`] for work that reports Python errors itself.
pub fn catch_panics<T>(work: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)) {
        Ok(result) => result,
        Err(panic) => {
            let reason =
                panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned());
            Err(InternalError::new_err(format!(
                "internal error (please report it): {}; reset the environment before using it again",
                reason.unwrap_or_else(|| "a Rust panic".into())
            )))
        }
    }
}

/// The value behind a pyclass's mutex, or an `EpisodeStateError`: while another call holds it (a step
/// under way on another thread, or a predictor calling the environment that asked it), since waiting
/// with the GIL held would deadlock with that call, which needs the GIL to return; or if an earlier panic
/// poisoned it.
pub fn lock<T>(m: &Mutex<T>) -> PyResult<MutexGuard<'_, T>> {
    m.try_lock().map_err(|e| match e {
        std::sync::TryLockError::WouldBlock => EpisodeStateError::new_err(
            "the environment is in use by another call (a step on another thread, or a predictor calling the \
             environment that asked it): an environment serves one call at a time",
        ),
        std::sync::TryLockError::Poisoned(_) => {
            EpisodeStateError::new_err("the environment was poisoned by an earlier panic; create a new one")
        }
    })
}

/// The value behind the mutex of an object whose calls never enter Python while they hold it (an
/// `Mpc`): another thread's call holding it finishes by itself, so this one waits, with the GIL
/// released (that call needs the GIL to return) and Ctrl-C still heard. Except on a rayon worker: one
/// that holds the lock further up its stack runs other jobs while it waits for its own (a Python
/// predictor calling the object inside a parallel evaluation), and waiting there would never end, so it
/// is refused as [`lock`] refuses.
pub fn lock_waiting<'a, T>(py: Python<'_>, m: &'a Mutex<T>, what: &str) -> PyResult<MutexGuard<'a, T>> {
    loop {
        match m.try_lock() {
            Ok(guard) => return Ok(guard),
            Err(TryLockError::WouldBlock) if rayon::current_thread_index().is_some() => {
                return Err(EpisodeStateError::new_err(format!(
                    "the {what} is in use by another call, and this call runs on a worker thread, where waiting \
                     for it could never end: give each thread (each predictor copy) its own {what}"
                )))
            }
            Err(TryLockError::WouldBlock) => {
                py.check_signals()?;
                py.detach(|| std::thread::sleep(std::time::Duration::from_micros(50)));
            }
            Err(TryLockError::Poisoned(_)) => {
                return Err(EpisodeStateError::new_err(format!(
                    "the {what} was poisoned by an earlier panic; create a new one"
                )))
            }
        }
    }
}
