//! Step infos as Python values: one environment's as a dict; a batch's in its ecosystem's layout
//! (Gymnasium's dict of arrays with `_key` masks, or stable-baselines3's list of dicts), built here once
//! per step so that the Python forms pass them on untouched.

use env::agent::{AutoresetMode, BatchAgentEnv, BatchStep, InfoLevel, StepInfo};
use env::{GameStats, LaneChangePhase, MpcStats, Role, Simulation};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

/// What a step's info holds: the config's level, plus the wall-clock solve times with `timing` (off by
/// default so that the same seed and actions give identical infos).
#[derive(Debug, Clone, Copy)]
pub struct InfoOptions {
    pub level: InfoLevel,
    pub timing: bool,
}

impl InfoOptions {
    /// The options of an environment of `config`, with or without the wall-clock times.
    pub fn of(config: &env::agent::AgentEnvConfig, timing: bool) -> Self {
        Self { level: config.info, timing }
    }
}

/// `info` as a Python dict (states as `[x, y, psi, v]` lists, inputs as `[a, delta]`). Keys and enum
/// names are interned Python strings: a step allocates only its values.
pub fn info_dict<'py>(py: Python<'py>, info: &StepInfo, options: InfoOptions) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let r = &info.record;
    d.set_item(intern!(py, "collision"), r.collision)?;
    d.set_item(intern!(py, "ev_off_road"), r.ev_off_road)?;
    d.set_item(intern!(py, "tv_off_road"), r.tv_off_road)?;
    if options.level == InfoLevel::Minimal {
        return Ok(d);
    }
    d.set_item(intern!(py, "time_s"), r.time_s)?;
    d.set_item(intern!(py, "step"), r.step)?;
    d.set_item(intern!(py, "distance_m"), r.distance_m)?;
    d.set_item(intern!(py, "ellipse_value"), r.ellipse_value)?;
    d.set_item(intern!(py, "ev_state"), <[f64; 4]>::from(r.ev_state))?;
    d.set_item(intern!(py, "tv_state"), <[f64; 4]>::from(r.tv_state))?;
    d.set_item(intern!(py, "ev_input"), <[f64; 2]>::from(r.ev_input))?;
    d.set_item(intern!(py, "tv_input"), <[f64; 2]>::from(r.tv_input))?;
    for (key, stats) in [(intern!(py, "ev_mpc"), &r.ev_mpc), (intern!(py, "tv_mpc"), &r.tv_mpc)] {
        match stats {
            Some(s) => d.set_item(key, mpc_dict(py, s, options.timing)?)?,
            None => d.set_item(key, py.None())?,
        }
    }
    d.set_item(intern!(py, "stage_costs"), &info.stage_costs)?;
    Ok(d)
}

fn mpc_dict<'py>(py: Python<'py>, s: &MpcStats, timing: bool) -> PyResult<Bound<'py, PyDict>> {
    let m = PyDict::new(py);
    m.set_item(intern!(py, "status"), PyString::intern(py, s.status.as_str()))?;
    m.set_item(intern!(py, "backend"), PyString::intern(py, s.backend.as_str()))?;
    m.set_item(intern!(py, "clarabel_stand_ins"), s.clarabel_stand_ins)?;
    m.set_item(intern!(py, "iterations"), s.iterations)?;
    if timing {
        m.set_item(intern!(py, "solve_time_us"), s.solve_time_us)?;
    }
    m.set_item(intern!(py, "max_safety_slack"), s.max_safety_slack)?;
    if let Some(g) = &s.game {
        let game = PyDict::new(py);
        game.set_item(intern!(py, "rounds"), g.rounds)?;
        game.set_item(intern!(py, "converged"), g.converged)?;
        game.set_item(intern!(py, "residual_m"), g.residual_m)?;
        m.set_item(intern!(py, "game"), game)?;
    }
    if let Some(phase) = s.lane_change {
        m.set_item(intern!(py, "lane_change"), PyString::intern(py, phase.as_str()))?;
    }
    Ok(m)
}

/// `(observations, rewards, terminated, truncated, infos)` of a batch step; `infos` in the layout of the
/// batch's autoreset mode (see [`batch_step_result`]).
pub type BatchStepResult<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyAny>,
);

/// A batch step as Python values. With [`AutoresetMode::NextStep`] (Gymnasium) `infos` is Gymnasium's
/// vector layout: one array per key over the environments (NaN, 0, false or `""` where an environment was
/// reset instead of stepped) and a boolean `_key` mask beside every key, at every level of nesting. With
/// [`AutoresetMode::SameStep`] (stable-baselines3) it is SB3's list of per-environment dicts (the single
/// environment's keys, `{}` for a reset), each with `TimeLimit.truncated` and, where an episode ended,
/// `terminal_observation`.
pub fn batch_step_result<'py>(
    py: Python<'py>,
    batch: &BatchAgentEnv,
    options: InfoOptions,
) -> PyResult<BatchStepResult<'py>> {
    let step = batch.last_step();
    let obs = PyArray1::from_slice(py, &step.observations).reshape([batch.num_envs(), batch.obs_len()])?.into_any();
    let infos = match batch.mode() {
        AutoresetMode::NextStep => vector_infos(py, batch, options)?.into_any(),
        AutoresetMode::SameStep => sb3_infos(py, step, options)?.into_any(),
    };
    Ok((
        obs,
        PyArray1::from_slice(py, &step.rewards),
        PyArray1::from_slice(py, &step.terminated),
        PyArray1::from_slice(py, &step.truncated),
        infos,
    ))
}

fn sb3_infos<'py>(py: Python<'py>, step: &BatchStep, options: InfoOptions) -> PyResult<Bound<'py, PyList>> {
    let list = PyList::empty(py);
    for (i, info) in step.infos.iter().enumerate() {
        let d = match info {
            Some(info) => info_dict(py, info, options)?,
            None => PyDict::new(py),
        };
        d.set_item(intern!(py, "TimeLimit.truncated"), step.truncated[i] && !step.terminated[i])?;
        if let Some(last) = step.final_observation(i) {
            d.set_item(intern!(py, "terminal_observation"), PyArray1::from_slice(py, last))?;
        }
        list.append(d)?;
    }
    Ok(list)
}

/// Sets `key` and its mask `_key` (the same mask object for every key).
macro_rules! masked {
    ($dict:expr, $mask:expr, $key:literal, $value:expr) => {{
        let py = $dict.py();
        $dict.set_item(intern!(py, $key), $value)?;
        $dict.set_item(intern!(py, concat!("_", $key)), $mask)?;
    }};
}

/// One array over the environments: `f` of each present item, `missing` where there is none.
fn filled<'py, T, E: numpy::Element + Copy>(
    py: Python<'py>,
    items: &[Option<T>],
    missing: E,
    f: impl Fn(&T) -> E,
) -> Bound<'py, PyArray1<E>> {
    PyArray1::from_iter(py, items.iter().map(|item| item.as_ref().map_or(missing, &f)))
}

/// Fixed-width rows over the environments as a `(n, W)` array, NaN rows where there is no item.
fn rows<'py, T, const W: usize>(
    py: Python<'py>,
    items: &[Option<T>],
    f: impl Fn(&T) -> [f64; W],
) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = items.iter().flat_map(|item| item.as_ref().map_or([f64::NAN; W], &f)).collect();
    Ok(PyArray1::from_vec(py, flat).reshape([items.len(), W])?.into_any())
}

/// Interned names as a NumPy object array (what Gymnasium's vector infos hold for strings).
fn names<'py, T>(
    py: Python<'py>,
    items: &[Option<T>],
    f: impl Fn(&T) -> &'static str,
) -> Bound<'py, PyArray1<Py<PyAny>>> {
    let values: Vec<Py<PyAny>> =
        items.iter().map(|item| PyString::intern(py, item.as_ref().map_or("", &f)).into_any().unbind()).collect();
    PyArray1::from_vec(py, values)
}

/// The step's infos in Gymnasium's vector layout. A sub-environment autoreset in this step took no step:
/// as in Gymnasium's own vector forms, its entries are its reset info (`vehicle_states`: both states, time,
/// step count, drivers), and the keys only a step has are masked out for it.
fn vector_infos<'py>(py: Python<'py>, batch: &BatchAgentEnv, options: InfoOptions) -> PyResult<Bound<'py, PyDict>> {
    let infos = &batch.last_step().infos;
    let d = PyDict::new(py);
    let mask = PyArray1::from_iter(py, infos.iter().map(Option::is_some));
    masked!(d, &mask, "collision", filled(py, infos, false, |i| i.record.collision));
    masked!(d, &mask, "ev_off_road", filled(py, infos, false, |i| i.record.ev_off_road));
    masked!(d, &mask, "tv_off_road", filled(py, infos, false, |i| i.record.tv_off_road));
    let full = options.level == InfoLevel::Full;
    let reset: Vec<bool> = infos.iter().map(Option::is_none).collect();
    state_infos(py, &d, batch, &reset, full)?;
    if !full {
        return Ok(d);
    }
    masked!(d, &mask, "distance_m", filled(py, infos, f64::NAN, |i| i.record.distance_m));
    masked!(d, &mask, "ellipse_value", filled(py, infos, f64::NAN, |i| i.record.ellipse_value));
    masked!(d, &mask, "ev_input", rows(py, infos, |i| <[f64; 2]>::from(i.record.ev_input))?);
    masked!(d, &mask, "tv_input", rows(py, infos, |i| <[f64; 2]>::from(i.record.tv_input))?);
    masked!(
        d,
        &mask,
        "stage_costs",
        filled(py, infos, f64::NAN, |i| i.stage_costs.first().copied().unwrap_or(f64::NAN))
    );
    let ev: Vec<Option<MpcStats>> = infos.iter().map(|i| i.as_ref().and_then(|i| i.record.ev_mpc)).collect();
    let tv: Vec<Option<MpcStats>> = infos.iter().map(|i| i.as_ref().and_then(|i| i.record.tv_mpc)).collect();
    if ev.iter().any(Option::is_some) {
        masked!(d, &mask, "ev_mpc", vector_mpc(py, &ev, &mask, options.timing)?);
    }
    if tv.iter().any(Option::is_some) {
        masked!(d, &mask, "tv_mpc", vector_mpc(py, &tv, &mask, options.timing)?);
    }
    Ok(d)
}

/// Every sub-environment's reset info (`vehicle_states`: both states, time, step count, drivers) in
/// Gymnasium's vector layout: a batch reset's infos.
pub fn vector_reset_infos<'py>(py: Python<'py>, batch: &BatchAgentEnv) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    state_infos(py, &d, batch, &vec![true; batch.num_envs()], false)?;
    Ok(d)
}

/// The keys a reset info shares with a step's (states, time, step count: the last step's values, or the
/// reset's where `reset`; present for every sub-environment with `full` infos, else only for those reset)
/// and, where some sub-environment was reset, those only a reset info has (the drivers' names).
fn state_infos<'py>(
    py: Python<'py>,
    d: &Bound<'py, PyDict>,
    batch: &BatchAgentEnv,
    reset: &[bool],
    full: bool,
) -> PyResult<()> {
    let any_reset = reset.contains(&true);
    if !full && !any_reset {
        return Ok(());
    }
    /// Where a sub-environment's entries come from.
    enum Source<'a> {
        Stepped(&'a StepInfo),
        Reset(&'a Simulation),
    }
    let sources: Vec<Option<Source>> = batch
        .last_step()
        .infos
        .iter()
        .zip(batch.envs())
        .zip(reset)
        .map(|((info, env), &reset)| match info {
            Some(info) if !reset => full.then_some(Source::Stepped(info)),
            _ => Some(Source::Reset(env.simulation())),
        })
        .collect();
    let present = PyArray1::from_iter(py, sources.iter().map(Option::is_some));
    let state = |role: Role| {
        move |s: &Source| match s {
            Source::Stepped(i) => {
                <[f64; 4]>::from(if role == Role::Ev { i.record.ev_state } else { i.record.tv_state })
            }
            Source::Reset(sim) => <[f64; 4]>::from(sim.state(role)),
        }
    };
    masked!(
        d,
        &present,
        "time_s",
        filled(py, &sources, f64::NAN, |s| match s {
            Source::Stepped(i) => i.record.time_s,
            Source::Reset(sim) => sim.time_s(),
        })
    );
    masked!(
        d,
        &present,
        "step",
        filled(py, &sources, 0i64, |s| match s {
            Source::Stepped(i) => i.record.step as i64,
            Source::Reset(sim) => sim.steps_taken() as i64,
        })
    );
    masked!(d, &present, "ev_state", rows(py, &sources, state(Role::Ev))?);
    masked!(d, &present, "tv_state", rows(py, &sources, state(Role::Tv))?);
    if !any_reset {
        return Ok(());
    }
    let reset_mask = PyArray1::from_slice(py, reset);
    let driver = |role: Role| -> Vec<Py<PyAny>> {
        batch
            .envs()
            .zip(reset)
            .map(|(env, &reset)| match reset {
                true => PyString::new(py, env.simulation().driver_name(role)).into_any().unbind(),
                false => py.None(),
            })
            .collect()
    };
    masked!(d, &reset_mask, "ev_driver", PyArray1::from_vec(py, driver(Role::Ev)));
    masked!(d, &reset_mask, "tv_driver", PyArray1::from_vec(py, driver(Role::Tv)));
    Ok(())
}

fn vector_mpc<'py>(
    py: Python<'py>,
    stats: &[Option<MpcStats>],
    mask: &Bound<'py, PyArray1<bool>>,
    timing: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let m = PyDict::new(py);
    masked!(m, mask, "status", names(py, stats, |s| s.status.as_str()));
    masked!(m, mask, "backend", names(py, stats, |s| s.backend.as_str()));
    masked!(m, mask, "clarabel_stand_ins", filled(py, stats, 0, |s| s.clarabel_stand_ins));
    masked!(m, mask, "iterations", filled(py, stats, 0, |s| s.iterations));
    masked!(m, mask, "max_safety_slack", filled(py, stats, f64::NAN, |s| s.max_safety_slack));
    if timing {
        masked!(m, mask, "solve_time_us", filled(py, stats, f64::NAN, |s| s.solve_time_us));
    }
    let games: Vec<Option<GameStats>> = stats.iter().map(|s| s.and_then(|s| s.game)).collect();
    if games.iter().any(Option::is_some) {
        let game = PyDict::new(py);
        masked!(game, mask, "rounds", filled(py, &games, 0, |g| g.rounds));
        masked!(game, mask, "converged", filled(py, &games, false, |g| g.converged));
        masked!(game, mask, "residual_m", filled(py, &games, f64::NAN, |g| g.residual_m));
        masked!(m, mask, "game", game);
    }
    let phases: Vec<Option<LaneChangePhase>> = stats.iter().map(|s| s.and_then(|s| s.lane_change)).collect();
    if phases.iter().any(Option::is_some) {
        masked!(m, mask, "lane_change", names(py, &phases, |p| p.as_str()));
    }
    Ok(m)
}
