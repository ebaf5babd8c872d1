//! `lanechange mpc`: one MPC solve from a JSON problem file, printed as JSON (errors name the bad field).

use std::path::PathBuf;

use clap::Args;
use controller::{ControlInput, Mpc, MpcConfig, MpcRequest, VehicleState};
use serde::{Deserialize, Serialize};

#[derive(Args)]
pub struct MpcArgs {
    /// Problem JSON: {"state": [x, y, psi, v], "y_ref": m, "v_ref": m/s, "tv_positions"?: N x [x, y],
    /// "alternative_tv_positions"?: N x [x, y] (a second prediction; the nearer one is used),
    /// "linearization_points"?: N x [x, y], "previous_input"?: [a, delta], "config"?: {MPC config fields} or a preset name}.
    #[arg(long)]
    problem: PathBuf,
}

/// One MPC problem as given on the command line.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Problem {
    state: VehicleState,
    y_ref: f64,
    v_ref: f64,
    #[serde(default, deserialize_with = "points")]
    tv_positions: Option<Vec<[f64; 2]>>,
    #[serde(default, deserialize_with = "points")]
    alternative_tv_positions: Option<Vec<[f64; 2]>>,
    #[serde(default, deserialize_with = "points")]
    linearization_points: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    previous_input: Option<ControlInput>,
    #[serde(default, deserialize_with = "env::mpc_config_or_preset")]
    config: MpcConfig,
}

/// `N x [x, y]` points, each checked for its two coordinates (serde's fixed-size arrays report a third one
/// as "trailing characters").
fn points<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<Option<Vec<[f64; 2]>>, D::Error> {
    let Some(rows) = Option::<Vec<Vec<f64>>>::deserialize(deserializer)? else { return Ok(None) };
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            <[f64; 2]>::try_from(row.as_slice()).map_err(|_| {
                serde::de::Error::custom(format!("point {i} has {} coordinates, expected [x, y]", row.len()))
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

#[derive(Serialize)]
struct Output {
    inputs: Vec<ControlInput>,
    states: Vec<VehicleState>,
    /// Safety slacks for k = 1..N (empty without `tv_positions`).
    slacks: Vec<f64>,
    /// Soft-bound slacks `[y, psi, v]` for k = 1..N.
    state_bound_slacks: Vec<[f64; 3]>,
    linearization_points: Vec<[f64; 2]>,
    status: controller::MpcStatus,
    solver_status: String,
    /// The QP backend whose plan this is (clarabel when it stood in for the condensed backend).
    backend: controller::QpBackendKind,
    clarabel_stand_ins: u32,
    iterations: u32,
    solve_time_us: f64,
    objective: Option<f64>,
}

pub fn run(args: MpcArgs) -> anyhow::Result<()> {
    // The MPC checks the request (and names a field given without `tv_positions`).
    let problem: Problem = super::read_json(&args.problem)?;
    let mut mpc = Mpc::new(problem.config)?;
    let mut request = MpcRequest::new(problem.state, problem.y_ref, problem.v_ref);
    if let Some(tv) = problem.tv_positions.as_deref() {
        request = request.with_tv_positions(tv);
    }
    if let Some(alternative) = problem.alternative_tv_positions.as_deref() {
        request = request.with_alternative_tv_positions(alternative);
    }
    if let Some(points) = problem.linearization_points.as_deref() {
        request = request.with_linearization_points(points);
    }
    if let Some(u) = problem.previous_input {
        request = request.with_previous_input(u);
    }
    let s = mpc.solve(&request)?;
    let out = Output {
        inputs: s.inputs,
        states: s.states,
        slacks: s.safety_slacks,
        state_bound_slacks: s.state_bound_slacks,
        linearization_points: s.linearization_points,
        status: s.status,
        solver_status: s.solver_status,
        backend: s.backend,
        clarabel_stand_ins: s.clarabel_stand_ins,
        iterations: s.iterations,
        solve_time_us: s.solve_time_us,
        objective: s.objective.is_finite().then_some(s.objective),
    };
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
