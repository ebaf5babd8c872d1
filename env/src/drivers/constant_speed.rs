//! A driver that keeps its speed (zero acceleration) and steers back to its lane centre: the simplest opponent.

use controller::ControlInput;

use super::{lane_keeping_steer, Driver, DriverContext, DriverDecision, DriverKind};
use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::DrivingTask;

/// Keeps its speed and the centre of its start lane; ignores the other vehicle and the task's lane change.
#[derive(Debug, Clone)]
pub struct ConstantSpeedDriver {
    lane_y: f64,
    steer_max: f64,
}

impl ConstantSpeedDriver {
    /// `steer_max`: steering limit, radians.
    pub fn new(steer_max: f64) -> Self {
        Self { lane_y: 0.0, steer_max }
    }
}

impl Driver for ConstantSpeedDriver {
    fn name(&self) -> &str {
        DriverKind::ConstantSpeed.as_str()
    }

    fn reset(&mut self, task: &DrivingTask, road: &Road) {
        self.lane_y = road.lane_center(task.lane);
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError> {
        Ok(DriverDecision::input(ControlInput::new(0.0, lane_keeping_steer(&ctx.own, self.lane_y, self.steer_max))))
    }

    fn clone_box(&self) -> Box<dyn Driver> {
        Box::new(self.clone())
    }
}
