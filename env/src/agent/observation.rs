//! Ego-centric observations: the agent's vehicle, the other vehicle relative to it, and optionally the
//! other's recent positions and predicted positions, all clipped to documented finite bounds that follow
//! the road (lateral entries) and the MPCs' speed bounds.

use controller::VehicleState;

use super::config::ObservationConfig;

/// Number of values of each block.
const KINEMATICS: usize = 8;
const HISTORY_POINTS: usize = 30;
const PREDICTION_POINTS: usize = 10;

/// Index layout and bounds of an observation vector (float32).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservationLayout {
    pub config: ObservationConfig,
    /// Road width `W`, metres: lateral positions are observed in `[-W, 2W]`, lateral offsets in
    /// `[-2W, 2W]`, the reference lane centre in `[0, W]` (a vehicle that leaves the road ends the episode).
    pub road_width_m: f64,
    /// Highest observed speed, metres per second: the MPCs' largest `v_max` plus 10.
    pub max_speed_m_s: f64,
}

/// Longitudinal offsets are observed in `[-MAX_DX_M, MAX_DX_M]`, metres.
const MAX_DX_M: f32 = 200.0;

/// `(name, unit)` of the kinematic entries, in order.
pub const KINEMATIC_ENTRIES: [(&str, &str); KINEMATICS] = [
    ("ego_y", "m"),
    ("ego_psi", "rad"),
    ("ego_v", "m/s"),
    ("ego_y_ref", "m"),
    ("other_dx", "m"),
    ("other_dy", "m"),
    ("other_psi", "rad"),
    ("other_v", "m/s"),
];

impl ObservationLayout {
    pub fn len(&self) -> usize {
        KINEMATICS
            + if self.config.history { 2 * HISTORY_POINTS } else { 0 }
            + if self.config.prediction { 2 * PREDICTION_POINTS } else { 0 }
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// Per-entry lower and upper bounds.
    pub fn bounds(&self) -> (Vec<f32>, Vec<f32>) {
        (0..self.len()).map(|i| self.bound(i)).unzip()
    }

    /// The lower and upper bound of entry `i` (computed, so that a step's clipping allocates nothing).
    fn bound(&self, i: usize) -> (f32, f32) {
        let (w, v) = (self.road_width_m as f32, self.max_speed_m_s as f32);
        let pi = std::f32::consts::PI;
        match i {
            0 => (-w, 2.0 * w),
            1 | 6 => (-pi, pi),
            2 | 7 => (0.0, v),
            3 => (0.0, w),
            4 => (-MAX_DX_M, MAX_DX_M),
            5 => (-2.0 * w, 2.0 * w),
            // The relative points after the kinematic block: `(dx, dy)` pairs.
            _ if (i - KINEMATICS).is_multiple_of(2) => (-MAX_DX_M, MAX_DX_M),
            _ => (-2.0 * w, 2.0 * w),
        }
    }

    /// Entry names (for documentation and `info`).
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = KINEMATIC_ENTRIES.iter().map(|(name, _)| name.to_string()).collect();
        if self.config.history {
            for i in 0..HISTORY_POINTS {
                names.extend([format!("history_{i}_dx"), format!("history_{i}_dy")]);
            }
        }
        if self.config.prediction {
            for k in 1..=PREDICTION_POINTS {
                names.extend([format!("prediction_{k}_dx"), format!("prediction_{k}_dy")]);
            }
        }
        names
    }

    /// Builds the observation of `ego` (reference lane centre `ego_y_ref`) facing `other`.
    pub fn build(
        &self,
        ego: &VehicleState,
        ego_y_ref: f64,
        other: &VehicleState,
        other_history: &[[f64; 2]],
        prediction: Option<&[[f64; 2]]>,
    ) -> Vec<f32> {
        let mut obs = vec![0.0; self.len()];
        self.write(ego, ego_y_ref, other, other_history, prediction, &mut obs);
        obs
    }

    /// [`build`](Self::build) into `obs` ([`len`](Self::len) values), allocating nothing.
    pub fn write(
        &self,
        ego: &VehicleState,
        ego_y_ref: f64,
        other: &VehicleState,
        other_history: &[[f64; 2]],
        prediction: Option<&[[f64; 2]]>,
        obs: &mut [f32],
    ) {
        obs.fill(0.0);
        let mut values = obs.iter_mut();
        let mut put = |v: f32| {
            if let Some(slot) = values.next() {
                *slot = v;
            }
        };
        for v in [ego.y, ego.psi, ego.v, ego_y_ref, other.x - ego.x, other.y - ego.y, other.psi, other.v] {
            put(v as f32);
        }
        let mut relative = |points: &[[f64; 2]]| {
            for p in points {
                put((p[0] - ego.x) as f32);
                put((p[1] - ego.y) as f32);
            }
        };
        if self.config.history {
            let start = other_history.len().saturating_sub(HISTORY_POINTS);
            relative(&other_history[start..]);
        }
        if self.config.prediction {
            // A short or missing prediction is padded with its last point (else the other's current
            // position): "stays where it was last seen", never "on top of the ego vehicle".
            let points = prediction.unwrap_or(&[]);
            let points = &points[..PREDICTION_POINTS.min(points.len())];
            relative(points);
            let pad = points.last().copied().unwrap_or([other.x, other.y]);
            for _ in points.len()..PREDICTION_POINTS {
                relative(&[pad]);
            }
        }
        for (i, v) in obs.iter_mut().enumerate() {
            let (lo, hi) = self.bound(i);
            *v = if v.is_finite() { v.clamp(lo, hi) } else { 0.0 };
        }
    }

    pub const PREDICTION_POINTS: usize = PREDICTION_POINTS;
}
