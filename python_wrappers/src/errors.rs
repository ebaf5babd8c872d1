//! Rust errors as Python exceptions, variant by variant; bad input is a `ValueError` subclass.

use env::EnvError;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::PyErr;

create_exception!(_core, ConfigError, PyValueError, "An invalid configuration value; the message names the field.");
create_exception!(_core, InvalidActionError, PyValueError, "An action that cannot be applied (NaN, wrong shape).");
create_exception!(_core, EpisodeStateError, PyRuntimeError, "`step` before `reset` or after the episode ended.");
create_exception!(_core, DriverError, PyRuntimeError, "A vehicle's driver failed (e.g. an oracle without a future).");
create_exception!(_core, InternalError, PyRuntimeError, "A bug in the Rust core (a caught panic); reset the environment.");

pub fn to_py(e: EnvError) -> PyErr {
    let message = e.to_string();
    match e {
        EnvError::Config { .. } => ConfigError::new_err(message),
        EnvError::InvalidAction { .. } => InvalidActionError::new_err(message),
        EnvError::State(_) => EpisodeStateError::new_err(message),
        EnvError::Driver { .. } => DriverError::new_err(message),
    }
}

/// Parses JSON config text, naming the path of a bad field.
pub fn parse_config<T: serde::de::DeserializeOwned>(what: &str, text: &str) -> Result<T, PyErr> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| ConfigError::new_err(format!("invalid {what} field `{}`: {}", e.path(), e.inner())))
}
