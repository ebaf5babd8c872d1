//! Trajectories recorded from the simulation, as training data for the predictor.

use controller::MpcConfig;

use crate::config::SimConfig;
use crate::drivers::{DriverKind, MpcDriver};
use crate::error::EnvError;
use crate::simulation::{Role, Simulation};

/// TV positions every `history_dt_s` (0.1 s) over `steps` control periods of `episodes` randomised
/// episodes (seeds `seed..seed + episodes`), the TV driven by an MPC with `tv_mpc` and the EV by its
/// constant-velocity MPC. Episodes that end early (collision, off-road) are kept up to their end.
///
/// Each trajectory starts with the straight pre-episode history, so that windows whose history has seen
/// only the first instants of a lane change exist. For a TV that changes lanes it is trimmed to start one
/// history length before the first position that shows the manoeuvre: a window whose history is all
/// straight while its future turns holds an onset that no predictor can see.
///
/// Every planned lane change is recorded (the scenarios' gap acceptance is switched off): the data are
/// about how the TV-MPC drives, and they stay those the shipped model was trained on.
pub fn record_tv_trajectories(config: &SimConfig, tv_mpc: &MpcConfig, episodes: usize, steps: usize, seed: u64) -> Result<Vec<Vec<[f64; 2]>>, EnvError> {
    let ev = DriverKind::CvMpc.build(&config.mpc(crate::Role::Ev), &config.vehicle)?;
    let tv: Box<dyn crate::drivers::Driver> = Box::new(MpcDriver::new(tv_mpc.clone())?);
    let mut config = config.clone();
    config.scenario.gap_acceptance = None;
    let mut sim = Simulation::new(config.clone(), ev, Some(tv))?;
    let per_step = config.substeps_per_period() / config.substeps_per_history_sample();
    let mut out = Vec::with_capacity(episodes);
    for e in 0..episodes {
        let task = sim.reset(Some(seed + e as u64))?.tv_task;
        let mut points = sim.history(Role::Tv).to_vec();
        let pre_history = points.len();
        for _ in 0..steps {
            let record = sim.step(None, None)?;
            let h = sim.history(Role::Tv);
            points.extend_from_slice(&h[h.len() - per_step..]);
            if record.terminated {
                break;
            }
        }
        let start = if task.target_lane == task.lane {
            0
        } else {
            // The reference switches at the first control step at or after the start time; the first
            // position off the straight line is one sample later.
            let onset_s = crate::scenario::first_control_step_at_or_after(task.lane_change_start_s, config.control_period_s);
            let first_turning = pre_history + (onset_s / config.history_dt_s).round() as usize;
            (first_turning + 1).saturating_sub(pre_history).min(points.len())
        };
        out.push(points.split_off(start));
    }
    Ok(out)
}
