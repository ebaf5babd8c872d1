//! Initial conditions and driving tasks: the paper's scenario (Sec. IV-B) and a seeded distribution of
//! randomised ones.

use controller::validation::{require_at_most, require_non_negative, require_positive};
use controller::{VehicleState, MAX_SPEED_M_S};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::EnvError;
use crate::road::Road;

/// Duration of the scripted lane change of the paper's path (its stage II), seconds: the paper scenario's,
/// and a lane-keeping task's placeholder.
pub const PAPER_LANE_CHANGE_DURATION_S: f64 = 4.0;

/// What a vehicle's driver is asked to do in an episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivingTask {
    /// Lane the vehicle starts in.
    pub lane: usize,
    /// Lane it should end up in (equal to `lane` for lane keeping).
    pub target_lane: usize,
    /// Time at which the lane change starts, seconds after reset.
    pub lane_change_start_s: f64,
    /// Duration of the lane-change manoeuvre for scripted drivers (stage II of the paper's path), seconds.
    pub lane_change_duration_s: f64,
    /// Reference speed, metres per second.
    pub reference_speed: f64,
}

impl DrivingTask {
    /// Keep `lane` at `reference_speed`.
    pub fn keep_lane(lane: usize, reference_speed: f64) -> Self {
        Self {
            lane,
            target_lane: lane,
            lane_change_start_s: 0.0,
            lane_change_duration_s: PAPER_LANE_CHANGE_DURATION_S,
            reference_speed,
        }
    }

    /// Whether the task's lane change (if it has one) is due at time `t_s`, seconds: at or after its
    /// start, to within 1e-9 s (the clock is a multiple of the control period, the start need not be).
    /// The one rule every driver and the scenario's reference follow.
    pub fn lane_change_due(&self, t_s: f64) -> bool {
        self.target_lane != self.lane && t_s + 1e-9 >= self.lane_change_start_s
    }

    /// Lane whose centre is the reference at time `t_s`.
    pub fn reference_lane_at(&self, t_s: f64) -> usize {
        if self.lane_change_due(t_s) {
            self.target_lane
        } else {
            self.lane
        }
    }
}

/// One episode's initial states and tasks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub ev_start: VehicleState,
    pub tv_start: VehicleState,
    pub ev_task: DrivingTask,
    pub tv_task: DrivingTask,
}

impl Scenario {
    /// The paper's scenario on its road ([`Road::default`]): EV `(28, 7.875, 0, 20)` keeping the middle
    /// lane at 20 m/s, TV `(36, 2.625, 0, 18)` changing from the bottom lane into the middle lane at once,
    /// reference 20 m/s (the `y` are the lanes' centres).
    pub fn paper() -> Self {
        let road = Road::default();
        Self {
            ev_start: VehicleState::new(28.0, road.lane_center(1), 0.0, 20.0),
            tv_start: VehicleState::new(36.0, road.lane_center(0), 0.0, 18.0),
            ev_task: DrivingTask::keep_lane(1, 20.0),
            tv_task: DrivingTask {
                lane: 0,
                target_lane: 1,
                lane_change_start_s: 0.0,
                lane_change_duration_s: PAPER_LANE_CHANGE_DURATION_S,
                reference_speed: 20.0,
            },
        }
    }

    pub fn validate(&self, road: &Road) -> Result<(), EnvError> {
        for (name, s) in [("ev_start", &self.ev_start), ("tv_start", &self.tv_start)] {
            require_reachable(format!("scenario.{name}"), s)?;
        }
        for (name, t) in [("ev_task", &self.ev_task), ("tv_task", &self.tv_task)] {
            t.validate_at(&format!("scenario.{name}"), road)?;
        }
        Ok(())
    }
}

/// `state` is one a simulation can be in ([`controller::is_reachable`]). A scenario's start and a
/// snapshot's vehicles are checked alike; the error names `field`.
pub(crate) fn require_reachable(field: String, state: &VehicleState) -> Result<(), EnvError> {
    if controller::is_reachable(state) {
        Ok(())
    } else {
        Err(EnvError::config(field, format!("needs {}, got {state:?}", controller::reachable_rule())))
    }
}

impl DrivingTask {
    /// Lanes of `road`, a non-negative reference speed and finite timing; an error names `prefix.field`
    /// (a scenario's task, or a driver's in a snapshot).
    pub fn validate_at(&self, prefix: &str, road: &Road) -> Result<(), EnvError> {
        for (name, lane) in [("lane", self.lane), ("target_lane", self.target_lane)] {
            if lane >= road.lane_count {
                return Err(EnvError::config(
                    format!("{prefix}.{name}"),
                    format!("must be a lane of the road, 0..{}, got {lane}", road.lane_count),
                ));
            }
        }
        require_non_negative(format_args!("{prefix}.reference_speed"), self.reference_speed)?;
        require_at_most(format_args!("{prefix}.reference_speed"), self.reference_speed, MAX_SPEED_M_S)?;
        if !self.lane_change_start_s.is_finite() {
            return Err(EnvError::config(
                format!("{prefix}.lane_change_start_s"),
                format!("must be finite, got {}", self.lane_change_start_s),
            ));
        }
        require_positive(format_args!("{prefix}.lane_change_duration_s"), self.lane_change_duration_s)?;
        Ok(())
    }
}

/// Ranges of the seeded scenario randomisation (all uniform).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioDistribution {
    /// EV initial speed range, metres per second.
    pub ev_speed: [f64; 2],
    /// TV initial speed range, metres per second.
    pub tv_speed: [f64; 2],
    /// EV reference speed, metres per second (paper: 20).
    pub ev_reference_speed: f64,
    /// TV reference speed range, metres per second.
    pub tv_reference_speed: [f64; 2],
    /// Longitudinal gap `x_TV - x_EV` range, metres.
    pub gap: [f64; 2],
    /// Range of the time at which the TV starts its lane change, seconds.
    pub lane_change_start: [f64; 2],
    /// Range of the duration of a scripted lane change, seconds.
    pub lane_change_duration: [f64; 2],
    /// Probability that the TV plans to change into the EV's lane; otherwise it keeps its lane.
    pub merge_probability: f64,
    /// Which planned cut-ins the TV carries out. Default on; `null`: all of them, however close.
    pub gap_acceptance: Option<GapAcceptance>,
}

/// A MOBIL-style safety criterion (after Kesting, Treiber & Helbing 2007, with a kinematic braking
/// distance in place of MOBIL's IDM acceleration) for the TV's cut-in: the lane change may
/// start only when the EV, its new follower, keeps `min_gap_m` bumper to bumper while braking at most
/// `max_imposed_braking_m_s2` to the TV's speed; both extrapolated at their initial speeds. Without it, a
/// randomised TV may swerve into the EV from beside it (a TV driven by the paper's MPC reaches the next
/// lane within a second), which no predictor can foresee from the TV's past. The paper's scenario
/// satisfies it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GapAcceptance {
    /// Smallest bumper-to-bumper gap the EV is left with, metres. Default 2.
    pub min_gap_m: f64,
    /// Largest deceleration the cut-in may impose on the EV, metres per second squared. Default 4
    /// (MOBIL's `b_safe`).
    pub max_imposed_braking_m_s2: f64,
}

impl Default for GapAcceptance {
    fn default() -> Self {
        Self { min_gap_m: 2.0, max_imposed_braking_m_s2: 4.0 }
    }
}

impl GapAcceptance {
    /// Largest accepted gap, metres: beyond a kilometre no cut-in is ever acceptable, so a larger value is
    /// a mistaken unit.
    pub const MAX_GAP_M: f64 = 1000.0;
    /// Largest accepted imposed braking, metres per second squared: ten times a car's hardest.
    pub const MAX_BRAKING_M_S2: f64 = 100.0;

    pub fn validate(&self) -> Result<(), EnvError> {
        self.validate_at("scenario.gap_acceptance")
    }

    /// [`validate`](Self::validate) for a criterion held at the config path `prefix`.
    pub fn validate_at(&self, prefix: &str) -> Result<(), EnvError> {
        require_non_negative(format_args!("{prefix}.min_gap_m"), self.min_gap_m)?;
        require_at_most(format_args!("{prefix}.min_gap_m"), self.min_gap_m, Self::MAX_GAP_M)?;
        require_positive(format_args!("{prefix}.max_imposed_braking_m_s2"), self.max_imposed_braking_m_s2)?;
        Ok(require_at_most(
            format_args!("{prefix}.max_imposed_braking_m_s2"),
            self.max_imposed_braking_m_s2,
            Self::MAX_BRAKING_M_S2,
        )?)
    }

    /// Centre-to-centre gap (metres) that a cut-in in front of an EV at `ev_speed` by a TV at `tv_speed`
    /// (metres per second), both `length_m` long, needs.
    pub fn required_gap_m(&self, ev_speed: f64, tv_speed: f64, length_m: f64) -> f64 {
        let closing = (ev_speed - tv_speed).max(0.0);
        length_m + self.min_gap_m + closing * closing / (2.0 * self.max_imposed_braking_m_s2)
    }

    /// Constant deceleration (metres per second squared) a follower at `follower_speed` needs to close down
    /// to `leader_speed` and keep `min_gap_m` bumper to bumper behind a leader `gap_m` ahead (centre to
    /// centre, both `length_m` long); infinite if the gap is already too small.
    pub fn required_braking(&self, gap_m: f64, follower_speed: f64, leader_speed: f64, length_m: f64) -> f64 {
        let room = gap_m - length_m - self.min_gap_m;
        let closing = (follower_speed - leader_speed).max(0.0);
        if room <= 0.0 {
            f64::INFINITY
        } else {
            closing * closing / (2.0 * room)
        }
    }

    /// For `changer` moving into the lane centred at `target_y` (lanes `lane_width_m` wide) beside `other`:
    /// the braking the changer then needs itself (if it ends up behind) and the braking it imposes on
    /// `other` (if it ends up ahead), metres per second squared; `None` if `other` is more than a lane
    /// width from the target lane's centre (not in it).
    pub fn cut_in_braking(
        &self,
        changer: &VehicleState,
        other: &VehicleState,
        target_y: f64,
        lane_width_m: f64,
        length_m: f64,
    ) -> Option<(f64, f64)> {
        if (other.y - target_y).abs() >= lane_width_m {
            return None;
        }
        let gap_ahead = changer.x - other.x;
        Some(if gap_ahead >= 0.0 {
            (0.0, self.required_braking(gap_ahead, other.v, changer.v, length_m))
        } else {
            (self.required_braking(-gap_ahead, changer.v, other.v, length_m), 0.0)
        })
    }

    /// Whether a cut-in starting `gap_m` (centre to centre, TV ahead positive) in front of the EV is safe.
    pub fn accepts(&self, gap_m: f64, ev_speed: f64, tv_speed: f64, length_m: f64) -> bool {
        gap_m >= self.required_gap_m(ev_speed, tv_speed, length_m)
    }

    /// When a cut-in planned for `planned_s` starts, seconds: then if the gap (changing at constant speeds
    /// from `initial_gap_m`) is acceptable when the manoeuvre really begins, at the first control step at
    /// or after it; else at the acceptable control step of `[lo, hi]` nearest to `planned_s`; `None` if
    /// there is none.
    #[allow(clippy::too_many_arguments)]
    fn start_time(
        &self,
        planned_s: f64,
        [lo, hi]: [f64; 2],
        control_period_s: f64,
        initial_gap_m: f64,
        ev_speed: f64,
        tv_speed: f64,
        length_m: f64,
    ) -> Option<f64> {
        let required = self.required_gap_m(ev_speed, tv_speed, length_m);
        let acceptable = |t: f64| initial_gap_m + (tv_speed - ev_speed) * t >= required;
        if acceptable(first_control_step_at_or_after(planned_s, control_period_s)) {
            return Some(planned_s);
        }
        let first = control_steps_at_or_after(lo, control_period_s) as i64;
        let last = (hi / control_period_s + 1e-9).floor() as i64;
        (first..=last)
            .map(|k| k as f64 * control_period_s)
            .filter(|&t| acceptable(t))
            .min_by(|a, b| (a - planned_s).abs().total_cmp(&(b - planned_s).abs()))
    }
}

/// Drivers act at multiples of the control period: a manoeuvre planned for `t_s` begins at the first one
/// at or after it, seconds.
pub fn first_control_step_at_or_after(t_s: f64, control_period_s: f64) -> f64 {
    control_steps_at_or_after(t_s, control_period_s) * control_period_s
}

/// The index of the first control step at or after `t_s` (to within a billionth of a period), as a float.
fn control_steps_at_or_after(t_s: f64, control_period_s: f64) -> f64 {
    (t_s / control_period_s - 1e-9).ceil().max(0.0)
}

impl Default for ScenarioDistribution {
    fn default() -> Self {
        Self {
            ev_speed: [17.0, 23.0],
            tv_speed: [15.0, 22.0],
            ev_reference_speed: 20.0,
            tv_reference_speed: [18.0, 22.0],
            gap: [8.0, 25.0],
            lane_change_start: [0.0, 2.0],
            lane_change_duration: [3.0, 6.0],
            merge_probability: 0.8,
            gap_acceptance: Some(GapAcceptance::default()),
        }
    }
}

impl ScenarioDistribution {
    pub fn validate(&self) -> Result<(), EnvError> {
        let ranges = [
            ("scenario.ev_speed", self.ev_speed),
            ("scenario.tv_speed", self.tv_speed),
            ("scenario.tv_reference_speed", self.tv_reference_speed),
            ("scenario.gap", self.gap),
            ("scenario.lane_change_start", self.lane_change_start),
            ("scenario.lane_change_duration", self.lane_change_duration),
        ];
        for (field, [lo, hi]) in ranges {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(EnvError::config(
                    field,
                    format!("must be a finite range [lo, hi] with lo <= hi, got [{lo}, {hi}]"),
                ));
            }
        }
        for (field, [lo, _]) in [
            ("scenario.ev_speed", self.ev_speed),
            ("scenario.tv_speed", self.tv_speed),
            ("scenario.tv_reference_speed", self.tv_reference_speed),
        ] {
            if lo < 0.0 {
                return Err(EnvError::config(field, format!("speeds must be >= 0, got {lo}")));
            }
        }
        // Starts and references within the speeds an MPC may be configured for.
        for (field, [_, hi]) in [
            ("scenario.ev_speed", self.ev_speed),
            ("scenario.tv_speed", self.tv_speed),
            ("scenario.tv_reference_speed", self.tv_reference_speed),
            ("scenario.ev_reference_speed", [self.ev_reference_speed; 2]),
        ] {
            require_at_most(field, hi, MAX_SPEED_M_S)?;
        }
        if self.lane_change_duration[0] <= 0.0 {
            return Err(EnvError::config("scenario.lane_change_duration", "must be > 0"));
        }
        // So that every drawn start is one a simulation can be in ([`require_reachable`]).
        let most_gap_m = controller::MAX_POSITION_M / 2.0;
        if self.gap[0].abs() > most_gap_m || self.gap[1].abs() > most_gap_m {
            return Err(EnvError::config(
                "scenario.gap",
                format!("must be within +-{most_gap_m} m, got {:?}", self.gap),
            ));
        }
        require_non_negative("scenario.ev_reference_speed", self.ev_reference_speed)?;
        if !(0.0..=1.0).contains(&self.merge_probability) {
            return Err(EnvError::config("scenario.merge_probability", "must be in [0, 1]"));
        }
        self.gap_acceptance.as_ref().map_or(Ok(()), GapAcceptance::validate)
    }

    /// Draws a scenario: the EV keeps a random lane, the TV starts in an adjacent lane and (with
    /// `merge_probability`) changes into the EV's lane: at the drawn time if the gap acceptance allows,
    /// else at the nearest control step of the `lane_change_start` range that it allows, else never. The
    /// number of random draws does not depend on the outcome, so a seed's other values stay the same.
    /// `vehicle_length_m` (metres) and `control_period_s` (seconds) are the simulation's.
    pub fn sample(&self, road: &Road, vehicle_length_m: f64, control_period_s: f64, rng: &mut impl Rng) -> Scenario {
        let ev_lane = rng.random_range(0..road.lane_count);
        let neighbours: Vec<usize> = [ev_lane.checked_sub(1), Some(ev_lane + 1).filter(|&l| l < road.lane_count)]
            .into_iter()
            .flatten()
            .collect();
        let tv_lane = if neighbours.is_empty() { ev_lane } else { neighbours[rng.random_range(0..neighbours.len())] };
        let merges = rng.random_bool(self.merge_probability);
        let ev_speed = uniform(rng, self.ev_speed);
        let tv_speed = uniform(rng, self.tv_speed);
        let gap = uniform(rng, self.gap);
        let planned_start_s = uniform(rng, self.lane_change_start);
        let lane_change_duration_s = uniform(rng, self.lane_change_duration);
        let tv_reference_speed = uniform(rng, self.tv_reference_speed);
        let cut_in_start_s = match (&self.gap_acceptance, merges) {
            (Some(acceptance), true) => acceptance.start_time(
                planned_start_s,
                self.lane_change_start,
                control_period_s,
                gap,
                ev_speed,
                tv_speed,
                vehicle_length_m,
            ),
            _ => Some(planned_start_s),
        };
        let ev_x = 0.0;
        Scenario {
            ev_start: VehicleState::new(ev_x, road.lane_center(ev_lane), 0.0, ev_speed),
            tv_start: VehicleState::new(ev_x + gap, road.lane_center(tv_lane), 0.0, tv_speed),
            ev_task: DrivingTask::keep_lane(ev_lane, self.ev_reference_speed),
            tv_task: DrivingTask {
                lane: tv_lane,
                target_lane: if merges && cut_in_start_s.is_some() { ev_lane } else { tv_lane },
                lane_change_start_s: cut_in_start_s.unwrap_or(planned_start_s),
                lane_change_duration_s,
                reference_speed: tv_reference_speed,
            },
        }
    }
}

fn uniform<R: Rng + ?Sized>(rng: &mut R, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}
