//! A TV that reacts to the EV: its planned lane change is a wish, re-decided every control step by a
//! MOBIL-style safety and incentive criterion on the current gap and speeds, and its MPC avoids its own
//! prediction of the other vehicle.

use controller::validation::{require_at_most, require_non_negative, require_positive};
use controller::{MpcConfig, VehicleState};
use predictor::{ConstantVelocity, PredictionRequest, TrajectoryPredictor};
use serde::{Deserialize, Serialize};

use super::{state_mismatch, Driver, DriverContext, DriverDecision, DriverKind, DriverState, MpcDriver};
use crate::config::SimConfig;
use crate::error::EnvError;
use crate::road::Road;
use crate::scenario::{DrivingTask, GapAcceptance};

/// Largest accepted politeness: beyond a few, a driver weighs the other's braking far above its own,
/// and a larger value is a mistaken unit rather than a driver.
pub const MAX_POLITENESS: f64 = 10.0;

/// Largest accepted threshold and wish bias, metres per second squared: ten times the hardest braking a
/// car manages. Beyond it either term alone decides every change, so a larger value is a mistaken unit.
pub const MAX_DECISION_ACCEL_M_S2: f64 = 100.0;

/// The lane-change decision of the `reactive_mpc` driver, after MOBIL (Kesting, Treiber & Helbing 2007,
/// "General lane-changing model MOBIL for car-following models", TRR 1999) with the kinematic braking
/// distance of [`GapAcceptance`] in place of the IDM accelerations: the decelerations below are those a
/// follower needs to keep `safety.min_gap_m` behind its leader while closing down to the leader's speed.
///
/// The planned lane change begins once both criteria hold: the **safety criterion** (neither vehicle
/// would have to brake harder than `safety.max_imposed_braking_m_s2`, MOBIL's `b_safe`) and the
/// **incentive criterion** `wish_bias - d_own - politeness * d_other > threshold` (the wish is a
/// mandatory change, MOBIL's bias towards the target lane; `d_own` is the braking the driver itself needs
/// behind the other vehicle in the target lane, `d_other` the braking it imposes on the other vehicle).
/// While the driven vehicle's centre is still in its own lane, a change whose safety criterion fails is
/// aborted (the reference returns to the own lane's centre) and may begin again later, when both criteria
/// hold again; once the centre is in the target lane the change is completed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReactiveConfig {
    /// The driver's own MPC (the vehicle's MPC config is the paper's lane-changing TV): the fields or a
    /// preset name. Default `"defensive"`: comfort weights, and a safety constraint linearised for car
    /// following, so that a reactive driver keeps its distance instead of swerving at the steering limit.
    /// Its unset lateral bounds follow the road; the vehicle's MPC config keeps its role as the physical
    /// input limits.
    #[serde(deserialize_with = "crate::config::mpc_config_or_preset")]
    pub mpc: MpcConfig,
    /// MOBIL's safety criterion on the current gap and speeds. Defaults: 2 m, 4 m/s^2 (MOBIL's `b_safe`).
    pub safety: GapAcceptance,
    /// MOBIL's politeness factor `p`: weight of the braking imposed on the other vehicle (realistic
    /// drivers: 0..0.5). Default 0.2.
    pub politeness: f64,
    /// MOBIL's switching threshold `a_thr`, metres per second squared. Default 0.2.
    pub threshold_m_s2: f64,
    /// MOBIL's bias towards the target lane of a mandatory change, metres per second squared. Default 1.
    pub wish_bias_m_s2: f64,
}

impl Default for ReactiveConfig {
    fn default() -> Self {
        Self {
            mpc: MpcConfig::defensive(),
            safety: GapAcceptance::default(),
            politeness: 0.2,
            threshold_m_s2: 0.2,
            wish_bias_m_s2: 1.0,
        }
    }
}

impl ReactiveConfig {
    /// Checks the decision's parameters (the MPC is checked against the road by [`SimConfig::validate`]).
    pub fn validate(&self) -> Result<(), EnvError> {
        self.safety.validate_at("reactive.safety")?;
        require_non_negative("reactive.politeness", self.politeness)?;
        require_at_most("reactive.politeness", self.politeness, MAX_POLITENESS)?;
        require_non_negative("reactive.threshold_m_s2", self.threshold_m_s2)?;
        require_at_most("reactive.threshold_m_s2", self.threshold_m_s2, MAX_DECISION_ACCEL_M_S2)?;
        require_positive("reactive.wish_bias_m_s2", self.wish_bias_m_s2)?;
        Ok(require_at_most("reactive.wish_bias_m_s2", self.wish_bias_m_s2, MAX_DECISION_ACCEL_M_S2)?)
    }

    /// Whether the driven vehicle `own` may change into the lane at `target_y` now, given the other vehicle
    /// (both `length_m` long, `lane_width_m` lanes): `starting` applies the incentive criterion too, a
    /// change under way needs only the safety criterion.
    pub fn allows(
        &self,
        own: &VehicleState,
        other: &VehicleState,
        target_y: f64,
        lane_width_m: f64,
        length_m: f64,
        starting: bool,
    ) -> bool {
        let Some((d_own, d_other)) = self.safety.cut_in_braking(own, other, target_y, lane_width_m, length_m) else {
            return true;
        };
        let b_safe = self.safety.max_imposed_braking_m_s2;
        let safe = d_own <= b_safe && d_other <= b_safe;
        let incentive = self.wish_bias_m_s2 - d_own - self.politeness * d_other > self.threshold_m_s2;
        safe && (!starting || incentive)
    }
}

/// Where the reactive driver's planned lane change stands after a control step's decision (in its MPC
/// statistics, so in the step's record and info).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LaneChangePhase {
    /// No lane change is due: none is planned, or its start time has not come.
    NotDue,
    /// Due but not begun: the safety or the incentive criterion fails, so the driver keeps its lane.
    Waiting,
    /// Under way, the vehicle's centre still in its own lane.
    Changing,
    /// Was under way and the safety criterion failed at this step: the reference is back at the own
    /// lane's centre (the next steps wait to begin again).
    Aborted,
    /// The centre is in the target lane: the change is completed (while the centre stays there).
    Completed,
}

impl LaneChangePhase {
    /// The phase's name in infos, as serde writes it.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::NotDue => "not_due",
            Self::Waiting => "waiting",
            Self::Changing => "changing",
            Self::Aborted => "aborted",
            Self::Completed => "completed",
        }
    }
}

/// The reactive driver (`reactive_mpc`): the paper's MPC with the safety constraint on its prediction of
/// the other vehicle (constant velocity by default), and a lane change decided every control step by
/// [`ReactiveConfig`]. A clone continues like the original.
#[derive(Clone)]
pub struct ReactiveMpcDriver {
    mpc: MpcDriver,
    decision: ReactiveConfig,
    length_m: f64,
    /// The episode's task: its lane change is the wish.
    task: Option<DrivingTask>,
    road: Road,
    /// Lane whose centre the MPC currently tracks.
    reference_lane: usize,
}

impl ReactiveMpcDriver {
    /// The driver of a simulation with config `sim`, with the constant-velocity prediction of the other
    /// vehicle.
    pub fn new(sim: &SimConfig) -> Result<Self, EnvError> {
        let mpc = sim.resolve_mpc(sim.reactive.mpc.clone());
        Self::with_predictor(DriverKind::ReactiveMpc.as_str(), sim, mpc, Box::new(ConstantVelocity))
    }

    /// Under `name`, with the decision of `sim.reactive`, the MPC `mpc` (bounds resolved) and `predictor`
    /// for the other vehicle (a user's, for instance).
    pub fn with_predictor(
        name: impl Into<String>,
        sim: &SimConfig,
        mpc: MpcConfig,
        predictor: Box<dyn TrajectoryPredictor>,
    ) -> Result<Self, EnvError> {
        let decision = sim.reactive.clone();
        let mpc = MpcDriver::named(name, mpc, predictor)?;
        Ok(Self { mpc, decision, length_m: sim.footprint.length, task: None, road: sim.road, reference_lane: 0 })
    }

    /// The lane whose centre the driver tracks now.
    pub fn reference_lane(&self) -> usize {
        self.reference_lane
    }

    /// The lane to track from now, and what that decision is.
    fn decide_lane(&self, task: &DrivingTask, ctx: &DriverContext<'_>) -> (usize, LaneChangePhase) {
        let wish = task.target_lane;
        if !task.lane_change_due(ctx.time_s) {
            return (task.lane, LaneChangePhase::NotDue);
        }
        let starting = self.reference_lane != wish;
        if !starting && self.road.lane_of(ctx.own.y) == wish {
            // Under way with the centre in the target lane: completed (an aborting vehicle that swings
            // over the line on its way back is not).
            return (wish, LaneChangePhase::Completed);
        }
        let allowed = self.decision.allows(
            &ctx.own,
            &ctx.other,
            self.road.lane_center(wish),
            self.road.lane_width,
            self.length_m,
            starting,
        );
        match (allowed, starting) {
            (true, _) => (wish, LaneChangePhase::Changing),
            (false, true) => (task.lane, LaneChangePhase::Waiting),
            (false, false) => (task.lane, LaneChangePhase::Aborted),
        }
    }
}

impl Driver for ReactiveMpcDriver {
    fn name(&self) -> &str {
        self.mpc.name()
    }

    fn sampling_time_s(&self) -> Option<f64> {
        self.mpc.sampling_time_s()
    }

    fn reset(&mut self, task: &DrivingTask, road: &Road) {
        self.task = Some(*task);
        self.road = *road;
        self.reference_lane = task.lane;
        self.mpc.reset(&DrivingTask::keep_lane(task.lane, task.reference_speed), road);
    }

    fn start_episode(&mut self) -> Result<(), EnvError> {
        self.mpc.start_episode()
    }

    fn prediction_request<'a>(&self, ctx: &DriverContext<'a>) -> Option<PredictionRequest<'a>> {
        self.mpc.prediction_request(ctx)
    }

    /// Its MPC's: a reactive driver on an oracle-style predictor reads the other vehicle's true future.
    fn other_future_steps(&self) -> usize {
        self.mpc.other_future_steps()
    }

    fn supply_prediction(&mut self, ctx: &DriverContext<'_>, positions: Vec<[f64; 2]>) -> Result<(), EnvError> {
        self.mpc.supply_prediction(ctx, positions)
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError> {
        let task = self.task.ok_or_else(|| EnvError::State(format!("{} driver used before reset", self.name())))?;
        let (lane, phase) = self.decide_lane(&task, ctx);
        self.reference_lane = lane;
        self.mpc.set_task(DrivingTask::keep_lane(lane, task.reference_speed));
        let mut decision = self.mpc.act(ctx)?;
        if let Some(stats) = decision.mpc.as_mut() {
            stats.lane_change = Some(phase);
        }
        Ok(decision)
    }

    fn clone_box(&self) -> Box<dyn Driver> {
        Box::new(self.clone())
    }

    fn state(&self) -> DriverState {
        DriverState::Reactive { reference_lane: self.reference_lane, mpc: Box::new(self.mpc.state()) }
    }

    fn set_state(&mut self, state: &DriverState) -> Result<(), EnvError> {
        match state {
            DriverState::Reactive { reference_lane, mpc } => {
                if *reference_lane >= self.road.lane_count {
                    return Err(EnvError::config(
                        "state.reference_lane",
                        format!("lane {reference_lane} of a road of {} lanes", self.road.lane_count),
                    ));
                }
                self.mpc.set_state(mpc)?;
                self.reference_lane = *reference_lane;
                Ok(())
            }
            other => Err(state_mismatch(self.name(), "reactive", other)),
        }
    }
}

#[cfg(test)]
mod tests {
    use controller::VehicleState;

    use super::ReactiveConfig;

    const LENGTH_M: f64 = 5.0;
    const LANE_M: f64 = 5.25;

    fn allows(own: VehicleState, other: VehicleState, starting: bool) -> bool {
        ReactiveConfig::default().allows(&own, &other, 7.875, LANE_M, LENGTH_M, starting)
    }

    #[test]
    fn the_safety_criterion_is_the_kinematic_braking_distance() {
        // TV ahead by 20 m, EV closing at 4 m/s: the EV needs 16 / (2 (20 - 5 - 2)) = 0.62 m/s^2.
        let tv = VehicleState::new(20.0, 2.625, 0.0, 18.0);
        assert!(allows(tv, VehicleState::new(0.0, 7.875, 0.0, 22.0), true));
        // Closing at 12 m/s the EV would need 144 / 26 = 5.5 m/s^2 > b_safe: no.
        assert!(!allows(tv, VehicleState::new(0.0, 7.875, 0.0, 30.0), true));
        // Side by side: no room at all.
        assert!(!allows(tv, VehicleState::new(17.0, 7.875, 0.0, 18.0), false));
        // TV behind a slower EV: the TV itself would brake, 16 / 26 = 0.62 m/s^2, safe.
        let ev_ahead = VehicleState::new(40.0, 7.875, 0.0, 16.0);
        assert!(allows(tv, ev_ahead, false));
        // An EV two lanes away does not matter.
        assert!(allows(tv, VehicleState::new(17.0, 13.125, 0.0, 18.0), true));
    }

    #[test]
    fn the_incentive_criterion_only_gates_the_start() {
        // The TV behind a slower EV must brake itself: 1 m/s^2 is safe, but 1 - 1 < 0.2: it does not
        // start; a change already under way continues. At 0.5 m/s^2, 1 - 0.5 > 0.2: it starts.
        let tv = VehicleState::new(0.0, 2.625, 0.0, 18.0);
        let closing = |d: f64| (2.0 * d * (20.0 - LENGTH_M - 2.0)).sqrt();
        let slower_ev = |d: f64| VehicleState::new(20.0, 7.875, 0.0, 18.0 - closing(d));
        assert!(!allows(tv, slower_ev(1.0), true));
        assert!(allows(tv, slower_ev(1.0), false));
        assert!(allows(tv, slower_ev(0.5), true));
    }
}
