//! MPC-backed meta-actions: instead of accelerations and steering angles, an agent chooses a reference
//! (keep, lane left or right, faster, slower) and its vehicle's own GRU-informed MPC - with its safety
//! constraint against the other vehicle - drives there. An agent can choose badly, but it cannot steer
//! into the other vehicle the way a continuous action can (HighwayEnv's meta-actions drive a
//! proportional controller without any safety layer).

use controller::MpcConfig;
use predictor::GruPredictor;
use serde::{Deserialize, Serialize};

use crate::drivers::{Driver, DriverState, MpcDriver};
use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::DrivingTask;

/// The meta-actions, in action-index order (action 0 keeps lane and speed).
pub const META_ACTIONS: [&str; 5] = ["keep", "lane_left", "lane_right", "faster", "slower"];

/// Reference speed change of `faster` / `slower`, metres per second.
pub const META_SPEED_STEP_M_S: f64 = 2.0;

/// How agents act: normalised continuous inputs (default) or meta-actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionKind {
    #[default]
    Continuous,
    Meta,
}

/// An agent vehicle's reference (lane, speed) and the MPC that tracks it.
#[derive(Clone)]
pub struct MetaController {
    driver: MpcDriver,
    lane: usize,
    speed_m_s: f64,
    max_speed_m_s: f64,
    road: Road,
}

impl MetaController {
    /// The GRU-MPC of `mpc` (the vehicle's own MPC config), its safety constraint on.
    pub fn new(mpc: &MpcConfig) -> Result<Self, EnvError> {
        let driver = MpcDriver::with_predictor(mpc.clone(), Box::new(GruPredictor::shipped()))?;
        Ok(Self { driver, lane: 0, speed_m_s: 0.0, max_speed_m_s: mpc.bounds.v_max, road: Road::default() })
    }

    /// Starts an episode with the task's starting lane and reference speed as the reference.
    pub fn reset(&mut self, task: &DrivingTask, road: &Road) {
        (self.lane, self.speed_m_s, self.road) = (task.lane, task.reference_speed, *road);
        self.driver.reset(&DrivingTask::keep_lane(self.lane, self.speed_m_s), road);
    }

    /// Applies meta-action `action` (an index into [`META_ACTIONS`]) to the reference; lanes stop at the
    /// road's edges, speeds at `[0, v_max]`. The MPC keeps its warm start.
    pub fn apply(&mut self, action: usize) -> Result<(), EnvError> {
        match action {
            0 => {}
            1 => self.lane = (self.lane + 1).min(self.road.lane_count - 1),
            2 => self.lane = self.lane.saturating_sub(1),
            3 => self.speed_m_s = (self.speed_m_s + META_SPEED_STEP_M_S).min(self.max_speed_m_s),
            4 => self.speed_m_s = (self.speed_m_s - META_SPEED_STEP_M_S).max(0.0),
            _ => {
                return Err(EnvError::InvalidAction {
                    vehicle: "agent".into(),
                    reason: format!("meta-action must be from 0 to {}, got {action}", META_ACTIONS.len() - 1),
                })
            }
        }
        self.driver.set_task(DrivingTask::keep_lane(self.lane, self.speed_m_s));
        Ok(())
    }

    /// The current reference: lane index and speed (m/s).
    pub fn reference(&self) -> (usize, f64) {
        (self.lane, self.speed_m_s)
    }

    /// The reference `(lane, speed m/s)` and the MPC driver's state, for snapshots.
    pub fn snapshot(&self) -> (usize, f64, DriverState) {
        (self.lane, self.speed_m_s, self.driver.state())
    }

    /// Puts back what [`snapshot`](Self::snapshot) returned, after a [`reset`](Self::reset) on `road`.
    pub fn restore(&mut self, state: &(usize, f64, DriverState), road: &Road) -> Result<(), EnvError> {
        let (lane, speed_m_s, driver) = state;
        if *lane >= road.lane_count || !(0.0..=self.max_speed_m_s).contains(speed_m_s) {
            return Err(EnvError::config(
                "state.meta",
                format!("reference (lane {lane}, {speed_m_s} m/s) outside the road's lanes or [0, v_max]"),
            ));
        }
        self.driver.set_state(driver)?;
        (self.lane, self.speed_m_s) = (*lane, *speed_m_s);
        Ok(())
    }

    pub fn driver_mut(&mut self) -> &mut dyn Driver {
        &mut self.driver
    }
}
