//! The paper's three-stage lane-change paths (Sec. III-A) and the stage-II cubic every user of the path shares.

use serde::{Deserialize, Serialize};

use super::SAMPLE_DT_S;
use crate::lanes::LaneLayout;

/// Stage II of the paper's lane change (Sec. III-A), the one definition used by the data set and the
/// scripted driver: `y(x) = y0 + 3 (yT - y0) s^2 - 2 (yT - y0) s^3`, `s = (x - x0) / (xT - x0)` clamped
/// to `[0, 1]` (so `y0` before `x0` and `yT` after `xT`; a degenerate `xT <= x0` is already at `yT`).
pub fn lane_change_lateral(y0: f64, y_target: f64, x0: f64, x_target: f64, x: f64) -> f64 {
    let s = if x_target > x0 { ((x - x0) / (x_target - x0)).clamp(0.0, 1.0) } else { 1.0 };
    let dy = y_target - y0;
    y0 + 3.0 * dy * s * s - 2.0 * dy * s * s * s
}

/// A three-stage lane-change path at constant speed (paper Sec. III-A): stage I straight in the original
/// lane, stage II the cubic `y(x) = y0 + 3 (yT - y0) s^2 - 2 (yT - y0) s^3`, `s = (x - x0) / (xT - x0)`,
/// stage III straight in the target lane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaneChangePath {
    /// Speed, metres per second.
    pub speed: f64,
    /// Lateral position of the original lane, metres.
    pub y_start: f64,
    /// Lateral position of the target lane, metres.
    pub y_target: f64,
    /// Stage durations (I, II, III), seconds. Paper: (2, 4, 2).
    pub stage_durations_s: [f64; 3],
    /// Longitudinal position at t = 0, metres.
    pub x_start: f64,
}

impl LaneChangePath {
    /// The paper's path at `speed`: bottom lane to middle lane, stages 2 s / 4 s / 2 s.
    pub fn paper(speed: f64) -> Self {
        let lanes = LaneLayout::default();
        Self {
            speed,
            y_start: lanes.lane_center(0),
            y_target: lanes.lane_center(1),
            stage_durations_s: [2.0, 4.0, 2.0],
            x_start: 0.0,
        }
    }

    pub fn duration_s(&self) -> f64 {
        self.stage_durations_s.iter().sum()
    }

    /// Position `[x, y]` at time `t` seconds (clamped to the path).
    pub fn position_at(&self, t: f64) -> [f64; 2] {
        let x = self.x_start + self.speed * t.clamp(0.0, self.duration_s());
        let x0 = self.x_start + self.speed * self.stage_durations_s[0];
        let x_target = x0 + self.speed * self.stage_durations_s[1];
        [x, self.lateral_at(x, x0, x_target)]
    }

    fn lateral_at(&self, x: f64, x0: f64, x_target: f64) -> f64 {
        lane_change_lateral(self.y_start, self.y_target, x0, x_target, x)
    }

    /// Points every 0.1 s from t = 0 to the end inclusive (81 for the paper's 8 s).
    pub fn points(&self) -> Vec<[f64; 2]> {
        let n = (self.duration_s() / SAMPLE_DT_S).round() as usize + 1;
        (0..n).map(|i| self.position_at(i as f64 * SAMPLE_DT_S)).collect()
    }
}
