//! Step infos as Python values: one environment's as a dict, a batch's as a dict of arrays.

use env::agent::{BatchStep, StepInfo};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `info` as a Python dict (states as `[x, y, psi, v]` lists, inputs as `[a, delta]`). Wall-clock solve
/// times only with `timing`, so that by default the same seed and actions give identical infos.
pub fn info_dict<'py>(py: Python<'py>, info: &StepInfo, timing: bool) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let r = &info.record;
    d.set_item("time_s", r.time_s)?;
    d.set_item("step", r.step)?;
    d.set_item("distance_m", r.rectangle_distance)?;
    d.set_item("ellipse_value", r.ellipse_value)?;
    d.set_item("collision", r.collision)?;
    d.set_item("ev_off_road", r.ev_off_road)?;
    d.set_item("tv_off_road", r.tv_off_road)?;
    d.set_item("ev_state", <[f64; 4]>::from(r.ev_state))?;
    d.set_item("tv_state", <[f64; 4]>::from(r.tv_state))?;
    d.set_item("ev_input", <[f64; 2]>::from(r.ev_input))?;
    d.set_item("tv_input", <[f64; 2]>::from(r.tv_input))?;
    for (key, stats) in [("ev_mpc", &r.ev_mpc), ("tv_mpc", &r.tv_mpc)] {
        match stats {
            Some(s) => {
                let m = PyDict::new(py);
                m.set_item("status", status_name(s.status))?;
                m.set_item("backend", s.backend.name())?;
                m.set_item("clarabel_fallbacks", s.clarabel_fallbacks)?;
                m.set_item("iterations", s.iterations)?;
                if timing {
                    m.set_item("solve_time_us", s.solve_time_us)?;
                }
                m.set_item("max_safety_slack", s.max_safety_slack)?;
                d.set_item(key, m)?;
            }
            None => d.set_item(key, py.None())?,
        }
    }
    d.set_item("stage_costs", info.stage_costs.clone())?;
    Ok(d)
}

/// The serde spelling of an MPC status, as in the CLI's JSON (`fallback_braking`).
pub fn status_name(status: controller::MpcStatus) -> String {
    serde_json::to_value(status).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default()
}

/// `(observations, rewards, terminated, truncated, final_observations, infos)` of a batch step.
pub type BatchStepResult<'py> =
    (Bound<'py, PyAny>, Vec<f64>, Vec<bool>, Vec<bool>, Vec<Option<Bound<'py, PyArray1<f32>>>>, Bound<'py, PyDict>);

/// A batch step as Python values (see ``BatchEnv.step``).
pub fn batch_step_result<'py>(
    py: Python<'py>,
    step: BatchStep,
    n: usize,
    obs_len: usize,
    timing: bool,
) -> PyResult<BatchStepResult<'py>> {
    let obs = PyArray1::from_vec(py, step.observations).reshape([n, obs_len])?.into_any();
    let finals = step.final_observations.into_iter().map(|o| o.map(|o| crate::arrays::observation(py, o))).collect();
    let infos = PyDict::new(py);
    let column = |f: fn(&StepInfo) -> f64| step.infos.iter().map(|i| i.as_ref().map_or(0.0, f)).collect::<Vec<f64>>();
    let flag = |f: fn(&StepInfo) -> bool| step.infos.iter().map(|i| i.as_ref().is_some_and(f)).collect::<Vec<bool>>();
    infos.set_item(
        "step",
        PyArray1::from_vec(
            py,
            step.infos.iter().map(|i| i.as_ref().map_or(0, |i| i.record.step as u64)).collect::<Vec<u64>>(),
        ),
    )?;
    let rows = |f: &dyn Fn(&StepInfo) -> Vec<f64>, width: usize| -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> =
            step.infos.iter().flat_map(|i| i.as_ref().map_or_else(|| vec![f64::NAN; width], f)).collect();
        Ok(PyArray1::from_vec(py, flat).reshape([n, width])?.into_any())
    };
    infos.set_item("ev_state", rows(&|i| <[f64; 4]>::from(i.record.ev_state).to_vec(), 4)?)?;
    infos.set_item("tv_state", rows(&|i| <[f64; 4]>::from(i.record.tv_state).to_vec(), 4)?)?;
    infos.set_item("ev_input", rows(&|i| <[f64; 2]>::from(i.record.ev_input).to_vec(), 2)?)?;
    infos.set_item("tv_input", rows(&|i| <[f64; 2]>::from(i.record.tv_input).to_vec(), 2)?)?;
    infos.set_item(
        "stage_costs",
        PyArray1::from_vec(py, column(|i| i.stage_costs.first().copied().unwrap_or(f64::NAN))),
    )?;
    for (key, pick) in [
        ("ev_mpc", (|i: &StepInfo| i.record.ev_mpc) as fn(&StepInfo) -> Option<env::MpcStats>),
        ("tv_mpc", |i: &StepInfo| i.record.tv_mpc),
    ] {
        let stats: Vec<Option<env::MpcStats>> = step.infos.iter().map(|i| i.as_ref().and_then(pick)).collect();
        if stats.iter().all(Option::is_none) {
            continue;
        }
        let m = PyDict::new(py);
        let status = |s: &Option<env::MpcStats>| s.map_or(String::new(), |s| status_name(s.status));
        m.set_item("status", stats.iter().map(status).collect::<Vec<String>>())?;
        m.set_item("backend", stats.iter().map(|s| s.map_or("", |s| s.backend.name())).collect::<Vec<&str>>())?;
        m.set_item(
            "clarabel_fallbacks",
            PyArray1::from_vec(py, stats.iter().map(|s| s.map_or(0, |s| s.clarabel_fallbacks)).collect::<Vec<u32>>()),
        )?;
        m.set_item(
            "iterations",
            PyArray1::from_vec(py, stats.iter().map(|s| s.map_or(0, |s| s.iterations)).collect::<Vec<u32>>()),
        )?;
        m.set_item(
            "max_safety_slack",
            PyArray1::from_vec(
                py,
                stats.iter().map(|s| s.map_or(f64::NAN, |s| s.max_safety_slack)).collect::<Vec<f64>>(),
            ),
        )?;
        infos.set_item(key, m)?;
    }
    infos.set_item("distance_m", PyArray1::from_vec(py, column(|i| i.record.rectangle_distance)))?;
    infos.set_item("ellipse_value", PyArray1::from_vec(py, column(|i| i.record.ellipse_value)))?;
    infos.set_item("time_s", PyArray1::from_vec(py, column(|i| i.record.time_s)))?;
    infos.set_item("collision", PyArray1::from_vec(py, flag(|i| i.record.collision)))?;
    infos.set_item("ev_off_road", PyArray1::from_vec(py, flag(|i| i.record.ev_off_road)))?;
    infos.set_item("tv_off_road", PyArray1::from_vec(py, flag(|i| i.record.tv_off_road)))?;
    if timing {
        let solve = |i: &StepInfo| i.record.ev_mpc.or(i.record.tv_mpc).map_or(f64::NAN, |m| m.solve_time_us);
        infos.set_item(
            "solve_time_us",
            PyArray1::from_vec(py, step.infos.iter().map(|i| i.as_ref().map_or(f64::NAN, solve)).collect::<Vec<f64>>()),
        )?;
    }
    infos.set_item("_info", PyArray1::from_vec(py, step.infos.iter().map(|i| i.is_some()).collect::<Vec<bool>>()))?;
    Ok((obs, step.rewards, step.terminated, step.truncated, finals, infos))
}
