//! The paper's MPC as a driver: without a predictor the TV's lane-changing MPC, with one the EV's safety-constrained MPC.

use controller::{Mpc, MpcConfig, MpcRequest};
use predictor::{PredictionRequest, TrajectoryPredictor};

use super::{Driver, DriverContext, DriverDecision, MpcStats};
use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::DrivingTask;

/// The paper's MPC as a driver. Without a predictor it is the TV's driver (tracks its task's lane, no
/// safety constraint); with one it is the ego vehicle's, whose safety constraint uses the other vehicle's
/// predicted positions.
pub struct MpcDriver {
    name: String,
    mpc: Mpc,
    predictor: Option<Box<dyn TrajectoryPredictor>>,
    task: Option<DrivingTask>,
    road: Road,
}

impl MpcDriver {
    /// MPC without safety constraint: follows its task (lane keeping or lane change).
    pub fn new(config: MpcConfig) -> Result<Self, EnvError> {
        let mpc = Mpc::new(config).map_err(|e| EnvError::config("mpc", e.to_string()))?;
        Ok(Self { name: "mpc".into(), mpc, predictor: None, task: None, road: Road::default() })
    }

    /// MPC whose safety constraint avoids the other vehicle as predicted by `predictor`.
    pub fn with_predictor(config: MpcConfig, predictor: Box<dyn TrajectoryPredictor>) -> Result<Self, EnvError> {
        let mut driver = Self::new(config)?;
        driver.name = format!("{}_mpc", predictor.name());
        driver.predictor = Some(predictor);
        Ok(driver)
    }

    pub fn mpc(&self) -> &Mpc {
        &self.mpc
    }

    /// Replaces the task (a new reference lane or speed) without resetting the MPC: its previous plan and
    /// warm start stay, as for a driver changing its mind on the road.
    pub fn set_task(&mut self, task: DrivingTask) {
        self.task = Some(task);
    }
}

impl Driver for MpcDriver {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self, task: &DrivingTask, road: &Road) {
        self.task = Some(*task);
        self.road = *road;
        self.mpc.reset();
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError> {
        let task = self.task.ok_or_else(|| EnvError::State(format!("{} driver used before reset", self.name)))?;
        let config = self.mpc.config();
        let y_ref = self.road.lane_center(task.reference_lane_at(ctx.time_s));
        let predicted = match self.predictor.as_mut() {
            Some(p) => {
                let request = PredictionRequest {
                    history: ctx.other_history,
                    history_dt_s: ctx.history_dt_s,
                    heading: ctx.other.psi,
                    speed: ctx.other.v,
                    steps: config.horizon,
                    step_dt_s: config.dt,
                    true_future: ctx.other_future,
                };
                Some(p.predict(&request).map_err(|e| EnvError::Driver { vehicle: self.name.clone(), reason: e.to_string() })?)
            }
            None => None,
        };
        let mut request = MpcRequest::new(ctx.own, y_ref, task.reference_speed).with_previous_input(ctx.previous_input);
        if let Some(p) = predicted.as_deref() {
            request = request.with_tv_positions(p);
        }
        let solution = self.mpc.solve(&request).map_err(|e| EnvError::Driver { vehicle: self.name.clone(), reason: e.to_string() })?;
        Ok(DriverDecision { input: solution.first_input(), mpc: Some(MpcStats::from_solution(&solution)), predicted_other: predicted })
    }

    fn other_future_steps(&self) -> usize {
        match &self.predictor {
            Some(p) if p.needs_true_future() => self.mpc.config().horizon,
            _ => 0,
        }
    }

    fn clone_box(&self) -> Box<dyn Driver> {
        Box::new(Self {
            name: self.name.clone(),
            mpc: self.mpc.clone(),
            predictor: self.predictor.clone(),
            task: self.task,
            road: self.road,
        })
    }
}
