//! The paper's MPC as a driver: without a predictor the TV's lane-changing MPC, with one the EV's safety-constrained MPC.

use controller::{Mpc, MpcConfig, MpcRequest, MpcSolution, VehicleState};
use predictor::{ConstantVelocity, PredictionRequest, TrajectoryPredictor};

use super::{
    mpc_state_error, state_mismatch, Driver, DriverContext, DriverDecision, DriverKind, DriverState, MpcStats,
};
use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::DrivingTask;

/// The paper's MPC as a driver. Without a predictor it is the TV's driver (tracks its task's lane, no
/// safety constraint); with one it is the ego vehicle's, whose safety constraint uses the other vehicle's
/// predicted positions. A clone continues like the original (same plan and warm start).
#[derive(Clone)]
pub struct MpcDriver {
    name: String,
    mpc: Mpc,
    predictor: Option<Box<dyn TrajectoryPredictor>>,
    task: Option<DrivingTask>,
    road: Road,
    /// The last call's plan, whose buffers the next call reuses (nothing carried: every call overwrites it).
    solution: MpcSolution,
    /// A prediction answered for the next act by a batched call ([`Driver::supply_prediction`]), with the
    /// context it answers. Not part of the state: the next act uses or drops it, and a reset drops it.
    supplied: Option<SuppliedPrediction>,
}

/// A supplied prediction and the context of its request: an act in any other context (the vehicle was
/// stepped with an external input in between, so the driver did not act) calls the predictor instead.
#[derive(Clone)]
struct SuppliedPrediction {
    time_s: f64,
    own: VehicleState,
    other: VehicleState,
    positions: Vec<[f64; 2]>,
}

impl SuppliedPrediction {
    fn answers(&self, ctx: &DriverContext<'_>) -> bool {
        (self.time_s, self.own, self.other) == (ctx.time_s, ctx.own, ctx.other)
    }
}

impl MpcDriver {
    /// MPC without safety constraint: follows its task (lane keeping or lane change).
    pub fn new(config: MpcConfig) -> Result<Self, EnvError> {
        let mpc = Mpc::new(config).map_err(|e| EnvError::config("mpc", e.to_string()))?;
        Ok(Self {
            name: DriverKind::Mpc.as_str().into(),
            mpc,
            predictor: None,
            task: None,
            road: Road::default(),
            solution: MpcSolution::default(),
            supplied: None,
        })
    }

    /// MPC whose safety constraint avoids the other vehicle as predicted by `predictor`, named after it
    /// (`gru_mpc` for the `gru` predictor).
    pub fn with_predictor(config: MpcConfig, predictor: Box<dyn TrajectoryPredictor>) -> Result<Self, EnvError> {
        let name = format!("{}_mpc", predictor.name());
        Self::named(name, config, predictor)
    }

    /// [`with_predictor`](Self::with_predictor) under a name of the caller's (a registered driver's).
    pub fn named(
        name: impl Into<String>,
        config: MpcConfig,
        predictor: Box<dyn TrajectoryPredictor>,
    ) -> Result<Self, EnvError> {
        let mut driver = Self::new(config)?;
        driver.name = name.into();
        driver.predictor = Some(predictor);
        Ok(driver)
    }

    pub fn mpc(&self) -> &Mpc {
        &self.mpc
    }

    /// The request to the predictor of an MPC of `config` in `ctx` (the other vehicle as observed, the
    /// road, this vehicle).
    fn request<'a>(config: &MpcConfig, ctx: &DriverContext<'a>) -> PredictionRequest<'a> {
        PredictionRequest {
            history: ctx.other_history,
            history_dt_s: ctx.history_dt_s,
            heading: ctx.other.psi,
            speed: ctx.other.v,
            steps: config.horizon,
            step_dt_s: config.sampling_time_s(),
            true_future: ctx.other_future,
            lanes: Some(*ctx.road),
            ego_state: Some(ctx.own.into()),
            ego_history: ctx.own_history,
        }
    }

    /// Replaces the task (a new reference lane or speed) without resetting the MPC: its previous plan and
    /// warm start stay, as for a driver changing its mind on the road.
    pub fn set_task(&mut self, task: DrivingTask) {
        self.task = Some(task);
    }
}

/// Why a request of a predictor that needs the true future carries none.
const UNKNOWN_FUTURE: &str = "its request had no true future: the other vehicle has no driver to simulate ahead (an \
                              agent or external inputs drive it), or this driver is itself a copy being simulated ahead";

impl Driver for MpcDriver {
    fn name(&self) -> &str {
        &self.name
    }

    fn sampling_time_s(&self) -> Option<f64> {
        Some(self.mpc.config().sampling_time_s())
    }

    fn reset(&mut self, task: &DrivingTask, road: &Road) {
        self.task = Some(*task);
        self.road = *road;
        self.mpc.reset();
        self.supplied = None;
    }

    fn start_episode(&mut self) -> Result<(), EnvError> {
        match self.predictor.as_mut() {
            Some(p) => p.reset().map_err(|e| EnvError::predictor_failed(self.name.clone(), &e)),
            None => Ok(()),
        }
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError> {
        let task = self.task.ok_or_else(|| EnvError::State(format!("{} driver used before reset", self.name)))?;
        let config = self.mpc.config();
        let y_ref = self.road.lane_center(task.reference_lane_at(ctx.time_s));
        let driver_error = |e: predictor::PredictorError| EnvError::predictor_failed(self.name.clone(), &e);
        let mut hedge = None;
        let supplied = self.supplied.take().filter(|s| s.answers(ctx));
        let predicted = match self.predictor.as_mut() {
            Some(p) => {
                let unknown_future = p.needs_true_future() && ctx.other_future.is_none();
                if !p.needs_true_future() {
                    hedge = onset_hedge(config, ctx).map_err(driver_error)?;
                }
                // A predictor may fall back when the future is unknown; one that fails is told why it is.
                let failed = |e| if unknown_future { driver_error(e).noting(UNKNOWN_FUTURE) } else { driver_error(e) };
                Some(match supplied {
                    Some(s) => s.positions,
                    None => p.predict(&Self::request(config, ctx)).map_err(failed)?,
                })
            }
            None => None,
        };
        let mut request = MpcRequest::new(ctx.own, y_ref, task.reference_speed).with_previous_input(ctx.previous_input);
        if let Some(p) = predicted.as_deref() {
            request = request.with_tv_positions(p);
        }
        if let Some(cv) = hedge.as_deref() {
            request = request.with_alternative_tv_positions(cv);
        }
        self.mpc.solve_into(&request, &mut self.solution).map_err(|e| EnvError::driver(self.name.clone(), e))?;
        Ok(DriverDecision {
            input: self.solution.first_input(),
            mpc: Some(MpcStats::from_solution(&self.solution)),
            predicted_other: predicted,
        })
    }

    fn prediction_request<'a>(&self, ctx: &DriverContext<'a>) -> Option<PredictionRequest<'a>> {
        self.predictor.as_ref().filter(|p| !p.needs_true_future()).map(|_| Self::request(self.mpc.config(), ctx))
    }

    fn supply_prediction(&mut self, ctx: &DriverContext<'_>, positions: Vec<[f64; 2]>) -> Result<(), EnvError> {
        if self.prediction_request(ctx).is_none() {
            return Err(EnvError::State(format!(
                "driver {} makes no prediction request to answer (no predictor, or one that needs the true future)",
                self.name
            )));
        }
        let horizon = self.mpc.config().horizon;
        if positions.len() != horizon {
            return Err(EnvError::State(format!(
                "driver {} needs a prediction of {horizon} positions (its horizon), got {}",
                self.name,
                positions.len()
            )));
        }
        self.supplied = Some(SuppliedPrediction { time_s: ctx.time_s, own: ctx.own, other: ctx.other, positions });
        Ok(())
    }

    /// Without a predictor the MPC has no safety constraint: it drives its lane and speed alone.
    fn reads_only_own_vehicle(&self) -> bool {
        self.predictor.is_none()
    }

    fn other_future_steps(&self) -> usize {
        match &self.predictor {
            Some(p) if p.needs_true_future() => self.mpc.config().horizon,
            _ => 0,
        }
    }

    fn clone_box(&self) -> Box<dyn Driver> {
        Box::new(self.clone())
    }

    fn state(&self) -> DriverState {
        DriverState::Mpc { task: self.task, mpc: self.mpc.state() }
    }

    fn set_state(&mut self, state: &DriverState) -> Result<(), EnvError> {
        match state {
            DriverState::Mpc { task, mpc } => {
                // Against the road of this driver's episode; one never reset (the snapshot of a simulation
                // that has not started an episode) has none yet, and its next reset sets the task anew.
                if let (Some(task), Some(_)) = (task, self.task) {
                    task.validate_at("state.task", &self.road)?;
                }
                self.mpc.set_state(mpc).map_err(mpc_state_error)?;
                self.task = *task;
                Ok(())
            }
            other => Err(state_mismatch(&self.name, "mpc", other)),
        }
    }
}

/// The constant-velocity prediction of the other vehicle over `config`'s horizon if its history shows a
/// manoeuvre that began within the onset hedge's window ([`controller::OnsetHedge`]), else `None`: the
/// prediction the safety constraint then also keeps clear of.
pub(super) fn onset_hedge(
    config: &MpcConfig,
    ctx: &DriverContext<'_>,
) -> Result<Option<Vec<[f64; 2]>>, predictor::PredictorError> {
    let window_s = config.safety.onset_hedge.window_s();
    if window_s > 0.0 && manoeuvre_began_within(ctx.other_history, ctx.history_dt_s, window_s) {
        let request = PredictionRequest::new(
            ctx.other_history,
            ctx.history_dt_s,
            ctx.other.psi,
            ctx.other.v,
            config.horizon,
            config.sampling_time_s(),
        );
        Ok(Some(ConstantVelocity.predict(&request)?))
    } else {
        Ok(None)
    }
}

/// Lateral speeds below this count as driving straight, metres per second.
const STILL_LATERAL_SPEED_M_S: f64 = 0.05;
/// A lateral displacement above this is a manoeuvre, metres.
const MANOEUVRE_DISPLACEMENT_M: f64 = 0.1;

/// Whether `history` (points `dt_s` apart, oldest first) shows a lateral manoeuvre that began within the
/// last `window_s` seconds: the vehicle was still `window_s` ago and has moved sideways since. Stateless,
/// so a snapshot of the driver needs nothing extra; with a history shorter than the window, false.
fn manoeuvre_began_within(history: &[[f64; 2]], dt_s: f64, window_s: f64) -> bool {
    let back = (window_s / dt_s).round() as usize;
    let n = history.len();
    if n < back + 2 {
        return false;
    }
    let (then, before_then, now) = (history[n - 1 - back][1], history[n - 2 - back][1], history[n - 1][1]);
    (then - before_then).abs() / dt_s < STILL_LATERAL_SPEED_M_S && (now - then).abs() > MANOEUVRE_DISPLACEMENT_M
}

#[cfg(test)]
mod tests {
    use super::manoeuvre_began_within;

    /// A TV straight for 3 s that starts moving sideways at sample `start` at 1 m/s.
    fn history(len: usize, start: usize) -> Vec<[f64; 2]> {
        (0..len).map(|i| [i as f64, 2.625 + 0.1 * i.saturating_sub(start) as f64]).collect()
    }

    #[test]
    fn a_manoeuvre_counts_as_beginning_only_within_the_window() {
        // Straight throughout: no manoeuvre.
        assert!(!manoeuvre_began_within(&history(30, 30), 0.1, 1.0));
        // Moving for the last 0.2 s and 0.9 s: began within 1 s.
        assert!(manoeuvre_began_within(&history(30, 27), 0.1, 1.0));
        assert!(manoeuvre_began_within(&history(30, 20), 0.1, 1.0));
        // Moving for 1.5 s: began before the window.
        assert!(!manoeuvre_began_within(&history(30, 14), 0.1, 1.0));
        // A 0.05 m drift is not a manoeuvre; a history shorter than the window says nothing.
        let drift: Vec<[f64; 2]> = (0..30).map(|i| [i as f64, 2.625 + if i == 29 { 0.05 } else { 0.0 }]).collect();
        assert!(!manoeuvre_began_within(&drift, 0.1, 1.0));
        assert!(!manoeuvre_began_within(&history(5, 3), 0.1, 1.0));
    }
}
