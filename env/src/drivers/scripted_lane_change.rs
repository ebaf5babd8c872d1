//! A driver that follows the paper's three-stage lane-change path with pure pursuit.

use controller::{BicycleModel, ControlInput};

use super::{lane_keeping_steer, state_mismatch, Driver, DriverContext, DriverDecision, DriverKind, DriverState};
use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::DrivingTask;

/// Follows the paper's lane-change path (Sec. III-A): straight until the task's start time, then the cubic
/// `y(x) = y0 + 3 (yT - y0) s^2 - 2 (yT - y0) s^3`, `s = (x - x0) / (xT - x0)`, over the task's duration at
/// constant speed, then straight in the target lane. Tracked with pure pursuit.
#[derive(Debug, Clone)]
pub struct ScriptedLaneChangeDriver {
    model: BicycleModel,
    steer_max: f64,
    task: Option<DrivingTask>,
    lane_ys: (f64, f64),
    /// `(x0, xT)` of stage II, fixed when the manoeuvre starts, metres.
    manoeuvre: Option<(f64, f64)>,
}

impl ScriptedLaneChangeDriver {
    pub fn new(model: BicycleModel, steer_max: f64) -> Self {
        Self { model, steer_max, task: None, lane_ys: (0.0, 0.0), manoeuvre: None }
    }
}

impl Driver for ScriptedLaneChangeDriver {
    fn name(&self) -> &str {
        DriverKind::Scripted.as_str()
    }

    fn reset(&mut self, task: &DrivingTask, road: &Road) {
        self.task = Some(*task);
        self.lane_ys = (road.lane_center(task.lane), road.lane_center(task.target_lane));
        self.manoeuvre = None;
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError> {
        let task = self.task.ok_or_else(|| EnvError::State("scripted driver used before reset".into()))?;
        let own = &ctx.own;
        let (y0, y_target) = self.lane_ys;
        if self.manoeuvre.is_none() && task.lane_change_due(ctx.time_s) {
            self.manoeuvre = Some((own.x, own.x + own.v * task.lane_change_duration_s));
        }
        let steer = match self.manoeuvre {
            Some((x0, x_target)) if own.x < x_target => {
                let lookahead = (own.v * 0.5).max(4.0);
                let xl = own.x + lookahead;
                let yl = predictor::dataset::lane_change_lateral(y0, y_target, x0, x_target, xl);
                let alpha = (yl - own.y).atan2(lookahead) - own.psi;
                (2.0 * self.model.wheelbase() * alpha.sin() / lookahead).atan().clamp(-self.steer_max, self.steer_max)
            }
            Some(_) => lane_keeping_steer(own, y_target, self.steer_max),
            None => lane_keeping_steer(own, y0, self.steer_max),
        };
        Ok(DriverDecision::input(ControlInput::new(0.0, steer)))
    }

    fn clone_box(&self) -> Box<dyn Driver> {
        Box::new(self.clone())
    }

    fn state(&self) -> DriverState {
        DriverState::Scripted { manoeuvre: self.manoeuvre }
    }

    fn set_state(&mut self, state: &DriverState) -> Result<(), EnvError> {
        match state {
            DriverState::Scripted { manoeuvre } => {
                self.manoeuvre = *manoeuvre;
                Ok(())
            }
            other => Err(state_mismatch("scripted", "scripted", other)),
        }
    }
}
