//! Trajectories recorded from the simulation, as training data for the predictor.

use controller::MpcConfig;
use predictor::dataset::ManoeuvreTrajectory;

use crate::config::SimConfig;
use crate::drivers::{DriverKind, MpcDriver};
use crate::error::EnvError;
use crate::simulation::{Role, Simulation};

/// TV positions every `history_dt_s` (0.1 s) over `steps` control periods of `episodes` randomised
/// episodes (seeds `seed..seed + episodes`), the TV driven by an MPC with `tv_mpc` and the EV by its
/// constant-velocity MPC. Episodes that end early (collision, off-road) are kept up to their end.
///
/// Each trajectory starts with the straight pre-episode history (the first point `history_len - 1`
/// samples before the start), so that windows whose history has seen only the first instants of a lane
/// change exist, and so do lane-keeping windows before it. A TV that changes lanes has its
/// [`onset_index`](ManoeuvreTrajectory::onset_index): the first position off the straight line (the
/// reference switches at the first control step at or after the planned start; the position one sample
/// later shows it).
///
/// Every planned lane change is recorded (the scenarios' gap acceptance is switched off): the data are
/// about how the TV-MPC drives.
pub fn record_tv_trajectories(
    config: &SimConfig,
    tv_mpc: &MpcConfig,
    episodes: usize,
    steps: usize,
    seed: u64,
) -> Result<Vec<ManoeuvreTrajectory>, EnvError> {
    let ev = DriverKind::CvMpc.build(config, crate::Role::Ev)?;
    config.validate_mpc("tv_mpc", tv_mpc)?;
    let tv: Box<dyn crate::drivers::Driver> = Box::new(MpcDriver::new(config.resolve_mpc(tv_mpc.clone()))?);
    let mut config = config.clone();
    config.scenario.gap_acceptance = None;
    let mut sim = Simulation::new(config.clone(), ev, Some(tv))?;
    let per_step = config.substeps_per_period() / config.substeps_per_history_sample();
    let mut out = Vec::with_capacity(episodes);
    for e in 0..episodes {
        let task = sim.reset(Some(seed + e as u64))?.tv_task;
        let mut points = sim.history(Role::Tv).to_vec();
        let now_index = points.len() - 1;
        for _ in 0..steps {
            let record = sim.step(None, None)?;
            let h = sim.history(Role::Tv);
            points.extend_from_slice(&h[h.len() - per_step..]);
            if record.terminated {
                break;
            }
        }
        let onset_index = (task.target_lane != task.lane).then(|| {
            let onset_s =
                crate::scenario::first_control_step_at_or_after(task.lane_change_start_s, config.control_period_s);
            now_index + (onset_s / config.history_dt_s).round() as usize + 1
        });
        // A manoeuvre planned after the episode's end never shows.
        let onset_index = onset_index.filter(|&i| i < points.len());
        out.push(ManoeuvreTrajectory { points, onset_index });
    }
    Ok(out)
}
