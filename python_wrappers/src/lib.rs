//! `lanechange_mpc._core`: the Rust core seen from Python. Only this crate depends on pyo3.

mod agent_env;
mod errors;

use env::{rollout, DriverKind, Scenario, SimConfig, Simulation};
use errors::{parse_config, to_py as to_py_err};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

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
        Some(text) => parse_config("config", text)?,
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
    m.add_class::<agent_env::AgentEnv>()?;
    m.add_class::<agent_env::BatchEnv>()?;
    let py = m.py();
    m.add("ConfigError", py.get_type::<errors::ConfigError>())?;
    m.add("InvalidActionError", py.get_type::<errors::InvalidActionError>())?;
    m.add("EpisodeStateError", py.get_type::<errors::EpisodeStateError>())?;
    m.add("DriverError", py.get_type::<errors::DriverError>())?;
    Ok(())
}
