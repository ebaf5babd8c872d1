//! `lanechange_mpc._core`: the Rust core seen from Python. Only this crate depends on pyo3.

use env::{rollout, DriverKind, EnvError, Scenario, SimConfig, Simulation};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// Bad input (config, actions, scenario) is a `ValueError`; anything else a `RuntimeError`.
fn to_py_err(e: EnvError) -> PyErr {
    match e {
        EnvError::Config { .. } | EnvError::InvalidAction { .. } => PyValueError::new_err(e.to_string()),
        EnvError::State(_) | EnvError::Driver { .. } => PyRuntimeError::new_err(e.to_string()),
    }
}

/// Runs the paper scenario (Sec. IV-B) and returns its trajectory as JSON, byte-identical to the
/// `paper_scenario.json` written by `lanechange paper`.
///
/// :param ev_driver: EV driver name (``"gru_mpc"``, ``"cv_mpc"``, ``"oracle_mpc"``, ...).
/// :param steps: number of 0.2 s control periods.
/// :param config_json: optional SimConfig as JSON (missing fields take the paper's values).
#[pyfunction]
#[pyo3(signature = (ev_driver = "gru_mpc", steps = 11, config_json = None))]
fn paper_scenario_json(py: Python<'_>, ev_driver: &str, steps: usize, config_json: Option<&str>) -> PyResult<String> {
    let config: SimConfig = match config_json {
        Some(text) => serde_json::from_str(text).map_err(|e| PyValueError::new_err(format!("invalid config: {e}")))?,
        None => SimConfig::default(),
    };
    let ev: DriverKind = ev_driver.parse().map_err(to_py_err)?;
    py.detach(|| {
        let mut sim = Simulation::with_drivers(config, ev, DriverKind::Mpc)?;
        sim.reset_to(Scenario::paper())?;
        rollout(&mut sim, steps)
    })
    .map_err(to_py_err)
    .and_then(|t| serde_json::to_string_pretty(&t).map_err(|e| PyRuntimeError::new_err(e.to_string())))
}

/// Names of the built-in drivers.
#[pyfunction]
fn driver_names() -> Vec<&'static str> {
    DriverKind::ALL.iter().map(|k| k.as_str()).collect()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(paper_scenario_json, m)?)?;
    m.add_function(wrap_pyfunction!(driver_names, m)?)?;
    Ok(())
}
