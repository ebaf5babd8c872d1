//! `lanechange_mpc._core`: the Rust core seen from Python. Only this crate depends on pyo3.

mod agent_env;
mod arrays;
mod batch_env;
mod drivers;
mod errors;
mod frames;
mod infos;
mod mpc;
mod predictors;
mod py_predictor;
mod snapshots;

use env::{rollout, DriverKind, DriverName, Scenario, SimConfig, Simulation};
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

/// Metrics of ``ev_driver`` against ``tv_driver`` over seeded randomised episodes (and the paper scenario
/// first when ``include_paper``), computed in parallel. Returns a JSON list of per-episode metrics.
/// ``drivers``: ``(name, predictor, mpc_json)`` specs of MPC drivers with Python predictors that the two
/// names may refer to (each episode drives with its own copy of a predictor, see
/// ``lanechange_mpc.drivers.copy_predictor``, called from the episode's thread). ``batched``: the
/// ``ev_driver``'s predictor, the very object its spec holds, when it is ``shared`` and has
/// ``predict_batch`` (the caller's to check): the episodes then run side by side, built on the calling
/// thread, and one ``predict_batch`` call per control period answers all their requests.
#[pyfunction]
#[pyo3(signature = (ev_driver, tv_driver, seeds, steps, include_paper = true, config_json = None, drivers = Vec::new(), batched = None))]
#[allow(clippy::too_many_arguments)]
fn evaluate_episodes(
    py: Python<'_>,
    ev_driver: &str,
    tv_driver: &str,
    seeds: Vec<u64>,
    steps: usize,
    include_paper: bool,
    config_json: Option<&str>,
    drivers: Vec<drivers::DriverSpec>,
    batched: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let config: SimConfig = match config_json {
        Some(text) => parse_config("config", text)?,
        None => SimConfig::default(),
    };
    let registry = drivers::registry(py, &drivers, drivers::PredictorObjects::CopiedPerDriver)?;
    let (ev, tv) = (DriverName::from(ev_driver), DriverName::from(tv_driver));
    let batched = batched.map(|object| py_predictor::PyPredictor::new(&object)).transpose()?;
    let evaluation = env::evaluation::Evaluation {
        config: &config,
        ev: &ev,
        tv: &tv,
        registry: &registry,
        seeds: &seeds,
        steps,
        include_paper,
    };
    let episodes = match &batched {
        None => run_interruptibly(py, &evaluation)?,
        // The batched predictor runs on this thread, where Python raises an interrupt inside its call.
        Some(predictor) => py.detach(|| {
            errors::guarded(|| {
                evaluation.run_in_lockstep(&mut |requests: &[predictor::PredictionRequest<'_>]| {
                    let owned = requests.iter().map(predictors::PyPredictionRequest::from_request).collect();
                    Python::attach(|py| predictor.answer_batch(py, ev_driver, owned))
                })
            })
        })?,
    };
    serde_json::to_string(&episodes).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// `evaluation.run` on the worker threads while this (Python's main) thread watches for an interrupt:
/// Python handles signals on its main thread only, and a Rust call holding it would leave Ctrl-C pending
/// until every episode had run. On an interrupt every episode stops at its next control period, and the
/// interrupt (`KeyboardInterrupt`, or what the signal handler raised) is the call's error.
fn run_interruptibly(
    py: Python<'_>,
    evaluation: &env::evaluation::Evaluation<'_>,
) -> PyResult<Vec<env::evaluation::EpisodeMetrics>> {
    use std::sync::atomic::{AtomicBool, Ordering};
    /// How long an interrupt may wait to be seen.
    const SIGNAL_POLL: std::time::Duration = std::time::Duration::from_millis(50);
    let stop = AtomicBool::new(false);
    py.detach(|| {
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::scope(|scope| {
            scope.spawn(|| {
                // A send fails only once the receiver is gone, and the scope keeps it until this returns.
                let _ = done.send(errors::guarded(|| evaluation.run_until(&stop, || {})));
            });
            let mut interrupt = None;
            loop {
                match finished.recv_timeout(SIGNAL_POLL) {
                    Ok(result) => return interrupt.map_or(result, Err),
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) if interrupt.is_none() => {
                        if let Err(e) = Python::attach(|py| py.check_signals()) {
                            stop.store(true, Ordering::Relaxed);
                            interrupt = Some(e);
                        }
                    }
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                        return Err(errors::InternalError::new_err("the evaluation thread ended without a result"));
                    }
                }
            }
        })
    })
}

/// ``(csv, markdown, summaries_json)`` of ``[(driver, [episode metrics]), ...]`` given as JSON.
#[pyfunction]
fn summarise(results_json: &str) -> PyResult<(String, String, String)> {
    let results: Vec<(String, Vec<env::evaluation::EpisodeMetrics>)> = parse_config("results", results_json)?;
    let rows: Vec<env::evaluation::DriverSummary> =
        results.iter().map(|(d, e)| env::evaluation::DriverSummary::from_episodes(d, e)).collect();
    let json = serde_json::to_string(&env::evaluation::summaries_json(&rows))
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok((env::evaluation::summaries_csv(&rows), env::evaluation::summaries_markdown(&rows), json))
}

/// The key columns of summaries (``summarise``'s JSON) as a plain-text table of at most ~120 characters.
#[pyfunction]
fn summaries_terminal(summaries_json: &str) -> PyResult<String> {
    let rows: Vec<env::evaluation::DriverSummary> = parse_config("summaries", summaries_json)?;
    Ok(env::evaluation::summaries_terminal(&rows))
}

/// Every `SimConfig` field with its default (the paper's values), as JSON.
#[pyfunction]
fn default_sim_config_json() -> PyResult<String> {
    serde_json::to_string(&SimConfig::default()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The environment config's defaults (drivers, reward, episode length; `sim` = `SimConfig`'s), as JSON:
/// the one place the Python keywords' defaults come from.
#[pyfunction]
fn default_agent_config_json() -> PyResult<String> {
    serde_json::to_string(&env::agent::AgentEnvConfig::default()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Names of the meta-actions (``action="meta"``), in action-index order.
#[pyfunction]
fn meta_action_names() -> Vec<&'static str> {
    env::agent::META_ACTIONS.to_vec()
}

/// Names of the built-in drivers.
#[pyfunction]
fn driver_names() -> Vec<&'static str> {
    DriverKind::ALL.iter().map(|k| k.as_str()).collect()
}

/// The EV drivers an evaluation compares unless told otherwise (`env::evaluation::BASELINE_EV_DRIVERS`).
#[pyfunction]
fn baseline_drivers() -> Vec<&'static str> {
    env::evaluation::BASELINE_EV_DRIVERS.iter().map(|k| k.as_str()).collect()
}

/// Names of the MPC presets, accepted wherever a config takes an MPC (`{"ev_mpc": "defensive"}`).
#[pyfunction]
fn mpc_presets() -> Vec<&'static str> {
    env::MpcConfig::preset_names().collect()
}

/// Mean wall time of one Rust `Mpc::solve` call on the same request, repeated `repeats` times on one
/// warm-started MPC, microseconds: the reference that `python -m lanechange_mpc.bench` compares
/// `Mpc.solve` from Python against.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn _bench_rust_mpc_solve_us(
    py: Python<'_>,
    config: &Bound<'_, PyAny>,
    state: [f64; 4],
    prediction: Vec<[f64; 2]>,
    y_ref: f64,
    v_ref: f64,
    repeats: usize,
) -> PyResult<f64> {
    let mut mpc = controller::Mpc::new(mpc::config_from(py, Some(config))?)
        .map_err(|e| errors::ConfigError::new_err(e.to_string()))?;
    let request = controller::MpcRequest::new(state.into(), y_ref, v_ref).with_tv_positions(&prediction);
    let started = std::time::Instant::now();
    for _ in 0..repeats.max(1) {
        mpc.solve(&request).map_err(|e| errors::ConfigError::new_err(e.to_string()))?;
    }
    Ok(started.elapsed().as_secs_f64() * 1e6 / repeats.max(1) as f64)
}

/// The CPUs this module's thread pool is pinned to, worker ``i`` on ``cpus[i % len(cpus)]``, or ``None``
/// when the scheduler places its workers (``LANECHANGE_PIN_THREADS=0``, one CPU, a thread count other
/// than one per allowed CPU, not Linux). Builds the pool if no parallel work has yet (a copy of rayon
/// private to this extension; vector environments, evaluations and batches build it at their first use,
/// so that a process forked after the import builds its own; one forked after the build cannot use it).
/// ``ConfigError`` for an invalid variable, ``EpisodeStateError`` in a process forked after the build.
#[pyfunction]
fn pinned_cpus() -> PyResult<Option<Vec<usize>>> {
    match env::threads::configure_global_pool().map_err(errors::pool_error)? {
        env::threads::ThreadPlacement::Pinned { cpus } => Ok(Some(cpus)),
        env::threads::ThreadPlacement::Free => Ok(None),
    }
}

/// `env::threads::check_pool_for` for this module's own parallel calls (`Mpc.solve_batch`,
/// `Gru.predict_batch`) of `items` items, which reach the pool from `pool_min` on.
pub(crate) fn ensure_thread_pool_for(items: usize, pool_min: usize) -> PyResult<()> {
    env::threads::check_pool_for(items, pool_min).map_err(errors::pool_error)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_RENDER_SIDE", env::agent::MAX_RENDER_SIDE)?;
    m.add("DEFAULT_RENDER_SIZE", env::agent::DEFAULT_RENDER_SIZE)?;
    m.add("MIN_RENDER_SIDE", env::agent::MIN_RENDER_SIDE)?;
    m.add("MAX_NUM_ENVS", env::agent::MAX_NUM_ENVS)?;
    m.add("MAX_EPISODES", env::evaluation::MAX_EPISODES)?;
    m.add("MAX_EPISODE_STEPS", env::agent::MAX_EPISODE_STEPS)?;
    m.add("DEFAULT_EPISODE_STEPS", env::agent::DEFAULT_EPISODE_STEPS)?;
    m.add_function(wrap_pyfunction!(paper_scenario_json, m)?)?;
    m.add_function(wrap_pyfunction!(pinned_cpus, m)?)?;
    m.add_function(wrap_pyfunction!(driver_names, m)?)?;
    m.add_function(wrap_pyfunction!(default_sim_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(default_agent_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(meta_action_names, m)?)?;
    m.add_function(wrap_pyfunction!(mpc_presets, m)?)?;
    m.add_function(wrap_pyfunction!(baseline_drivers, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_episodes, m)?)?;
    m.add_function(wrap_pyfunction!(summarise, m)?)?;
    m.add_function(wrap_pyfunction!(summaries_terminal, m)?)?;
    m.add_function(wrap_pyfunction!(_bench_rust_mpc_solve_us, m)?)?;
    m.add_class::<agent_env::AgentEnv>()?;
    m.add_class::<batch_env::BatchEnv>()?;
    m.add_class::<mpc::PyMpc>()?;
    m.add_class::<mpc::PyMpcSolution>()?;
    m.add_class::<mpc::PyMpcBatchSolution>()?;
    m.add_class::<predictors::PyPredictionRequest>()?;
    m.add_class::<predictors::PyGru>()?;
    m.add_class::<predictors::PyConstantVelocity>()?;
    let py = m.py();
    m.add("ConfigError", py.get_type::<errors::ConfigError>())?;
    m.add("InvalidActionError", py.get_type::<errors::InvalidActionError>())?;
    m.add("EpisodeStateError", py.get_type::<errors::EpisodeStateError>())?;
    m.add("DriverError", py.get_type::<errors::DriverError>())?;
    m.add("InternalError", py.get_type::<errors::InternalError>())?;
    Ok(())
}
