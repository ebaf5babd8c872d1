//! Environment snapshots crossing into Python: `from_state` reads either form (the JSON of `get_state`, the
//! binary of `get_state_bytes`), and pickling goes through the binary one.

use env::agent::{misread_json, SnapshotKind};
use env::EnvError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyType};
use serde::de::DeserializeOwned;

use crate::errors::{parse_large, to_py, ConfigError};

/// What `__reduce__` of an environment class returns: `from_state` and its arguments (the binary
/// full-state snapshot, the timing flag, the driver specs `D`: one list, or one list per sub-environment).
pub type Reduced<'py, D> = (Bound<'py, PyAny>, (Bound<'py, PyBytes>, bool, D));

/// `__reduce__` of an environment class `class` (``AgentEnv`` or ``BatchEnv``): its `from_state` with the
/// binary snapshot `state`, the timing flag and `drivers` (copies of the specs: `crate::drivers::clone_specs`).
pub fn reduced<'py, D>(
    class: &Bound<'py, PyType>,
    state: Result<Vec<u8>, EnvError>,
    timing: bool,
    drivers: D,
) -> PyResult<Reduced<'py, D>> {
    Ok((class.getattr("from_state")?, (state_bytes(class.py(), state)?, timing, drivers)))
}

/// `get_state` of an environment class: its snapshot as JSON.
pub fn state_json<T: serde::Serialize>(snapshot: &T) -> PyResult<String> {
    serde_json::to_string(snapshot).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}

/// `get_state_bytes` of an environment class: its binary snapshot (`to_bytes`) as Python `bytes`.
pub fn state_bytes(py: Python<'_>, state: Result<Vec<u8>, EnvError>) -> PyResult<Bound<'_, PyBytes>> {
    Ok(PyBytes::new(py, &state.map_err(to_py)?))
}

/// The snapshot of `kind` in `state`: `bytes` in the binary form (read by `from_bytes`), `str` as JSON.
/// Errors name `what` (or say what the binary header would: the other kind, another version) and never
/// lose the caller's environment (nothing is built until the whole snapshot reads).
pub fn read_snapshot<T: DeserializeOwned>(
    kind: SnapshotKind,
    what: &str,
    state: &Bound<'_, PyAny>,
    from_bytes: fn(&[u8]) -> Result<T, EnvError>,
) -> PyResult<T> {
    if let Ok(bytes) = state.cast::<PyBytes>() {
        return from_bytes(bytes.as_bytes()).map_err(to_py);
    }
    match state.extract::<&str>() {
        Ok(text) => parse_large(what, text).map_err(|e| misread_json(kind, text).map_or(e, to_py)),
        Err(_) => Err(ConfigError::new_err(format!(
            "invalid {what}: expected the str of get_state() or the bytes of get_state_bytes(), got {}",
            state.get_type().name()?
        ))),
    }
}

/// The dotted path of the first field in which `a` and `b` differ (`None` when they are equal): what
/// `set_state` names when a snapshot comes from an environment configured otherwise. Serialised only
/// when they differ, so the common equal case costs a comparison.
pub fn config_difference<T: PartialEq + serde::Serialize>(a: &T, b: &T) -> Option<String> {
    if a == b {
        return None;
    }
    let whole = || "config".to_owned();
    match (serde_json::to_value(a), serde_json::to_value(b)) {
        (Ok(a), Ok(b)) => Some(first_difference(&a, &b).unwrap_or_else(whole)),
        _ => Some(whole()),
    }
}

fn first_difference(a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            x.keys().chain(y.keys().filter(|k| !x.contains_key(*k))).find_map(|key| match (x.get(key), y.get(key)) {
                (Some(p), Some(q)) => first_difference(p, q).map(|inner| format!("{key}{}", continued(&inner))),
                _ => Some(key.clone()),
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| first_difference(p, q).map(|inner| format!("[{i}]{}", continued(&inner)))),
        _ => (a != b).then(String::new),
    }
}

/// The rest of a path after a field or index: `.field`, `[index]` or nothing.
fn continued(inner: &str) -> String {
    if inner.is_empty() || inner.starts_with('[') {
        inner.to_owned()
    } else {
        format!(".{inner}")
    }
}
