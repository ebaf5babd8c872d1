//! MPC drivers whose predictor is a Python object, registered by name for the environments, batches and
//! evaluations built from Python (`lanechange_mpc.MpcDriver` hands them over as specs).

use std::sync::Arc;

use controller::MpcConfig;
use env::{DriverFactory, DriverRegistry, EnvError, MpcDriver, ReactiveMpcDriver};
use predictor::TrajectoryPredictor;
use pyo3::prelude::*;

use crate::errors::{parse_config, to_py, ConfigError};
use crate::py_predictor::PyPredictor;

/// `(name, predictor, mpc, reactive)`: a registered MPC driver, its predictor object, its MPC config as
/// JSON (fields or a preset name; `None`: the config of the vehicle it drives, or `reactive.mpc` for a
/// reactive driver), and whether it is a reactive driver (`reactive_mpc` on this predictor).
pub type DriverSpec = (String, Py<PyAny>, Option<String>, bool);

/// An MPC config from JSON holding either its fields or a preset name (errors name the field).
pub fn mpc_config_from_json(what: &str, text: &str) -> PyResult<MpcConfig> {
    let value: serde_json::Value = parse_config(what, text)?;
    if !(value.is_object() || value.is_string()) {
        return Err(ConfigError::new_err(format!(
            "invalid {what}: expected a preset name or a dict of fields, got the JSON {}",
            json_kind(&value)
        )));
    }
    let config = match value.as_str() {
        Some(preset) => {
            MpcConfig::preset(preset).map_err(|e| ConfigError::new_err(format!("invalid {what}: {}", e.reason)))?
        }
        None => parse_config(what, text)?,
    };
    config.validate().map_err(|e| ConfigError::new_err(format!("invalid {what} field `{}`: {}", e.field, e.reason)))?;
    Ok(config)
}

/// What kind of JSON value `value` is, for an error message.
fn json_kind(value: &serde_json::Value) -> &'static str {
    match value {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "bool",
        serde_json::Value::Number(_) => "number",
        serde_json::Value::String(_) => "string",
        serde_json::Value::Array(_) => "array (a list)",
        serde_json::Value::Object(_) => "object",
    }
}

/// The registry of `specs`: each builds an [`MpcDriver`] (or a [`ReactiveMpcDriver`]) named as
/// registered, on its own MPC config (lateral bounds resolved on the simulation's road, checked like the
/// simulation's own MPCs) or the driven vehicle's (`reactive.mpc` for a reactive driver), calling the
/// predictor objects as `objects` says.
pub fn registry(py: Python<'_>, specs: &[DriverSpec], objects: PredictorObjects) -> PyResult<DriverRegistry> {
    let mut registry = DriverRegistry::new();
    for spec in specs {
        let (name, factory) = factory(py, spec, objects)?;
        registry.register(&name, factory).map_err(to_py)?;
    }
    Ok(registry)
}

/// Which Python object each driver built from a spec calls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PredictorObjects {
    /// The spec's own object: an environment's drivers (a batch has one spec list per sub-environment,
    /// each with its own objects, made on the Python side).
    Given,
    /// A copy of it per driver built, a deep copy unless it is `shared` ([`PyPredictor::own_copy`]): an
    /// evaluation's episodes.
    CopiedPerDriver,
}

/// The name and factory of one spec (see [`registry`]).
pub fn factory(
    py: Python<'_>,
    (name, object, mpc, reactive): &DriverSpec,
    objects: PredictorObjects,
) -> PyResult<(String, DriverFactory)> {
    let predictor = PyPredictor::new(object.bind(py))?;
    let mpc =
        mpc.as_deref().map(|text| mpc_config_from_json(&format!("driver `{name}` MPC config"), text)).transpose()?;
    let (driver_name, reactive) = (name.clone(), *reactive);
    let factory: DriverFactory = Arc::new(move |sim, role| -> Result<Box<dyn env::Driver>, EnvError> {
        let config = match &mpc {
            Some(own) => {
                sim.validate_mpc(&driver_name, own)?;
                sim.resolve_mpc(own.clone())
            }
            None if reactive => sim.resolve_mpc(sim.reactive.mpc.clone()),
            None => sim.mpc(role),
        };
        let predictor: Box<dyn TrajectoryPredictor> = match objects {
            PredictorObjects::Given => Box::new(predictor.on_same_object()),
            PredictorObjects::CopiedPerDriver => Box::new(
                predictor.own_copy(&driver_name).map_err(|e| EnvError::predictor_failed(driver_name.clone(), &e))?,
            ),
        };
        Ok(if reactive {
            Box::new(ReactiveMpcDriver::with_predictor(driver_name.clone(), sim, config, predictor)?)
        } else {
            Box::new(MpcDriver::named(driver_name.clone(), config, predictor)?)
        })
    });
    Ok((name.clone(), factory))
}

/// Refuses `copy()` of a core whose drivers call Python predictors (`has_python_drivers`): its copy must
/// call copies of those objects, which only the caller can make, so such a core is copied through its
/// snapshot and copied predictors (what `copy.deepcopy` of the forms does). A clone in Rust would also
/// copy the predictors while the environment is held, where a predictor that refers to its environment
/// would wait for itself.
pub fn check_copyable(has_python_drivers: bool) -> PyResult<()> {
    if has_python_drivers {
        return Err(crate::errors::ConfigError::new_err(
            "copy() of an environment whose drivers call Python predictors: use get_state_bytes() and from_state() \
             with copies of the predictors (as copy.deepcopy of lanechange_mpc's environments does)",
        ));
    }
    Ok(())
}

/// Copies of `specs` (new references to the same predictor objects).
pub fn clone_specs(py: Python<'_>, specs: &[DriverSpec]) -> Vec<DriverSpec> {
    specs
        .iter()
        .map(|(name, object, mpc, reactive)| (name.clone(), object.clone_ref(py), mpc.clone(), *reactive))
        .collect()
}
