//! Ego-centric observations: the agent's vehicle, the other vehicle relative to it, and optionally the
//! other's recent positions and predicted positions, all clipped to documented finite bounds.

use controller::VehicleState;

use super::config::ObservationConfig;

/// Number of values of each block.
const KINEMATICS: usize = 8;
const HISTORY_POINTS: usize = 30;
const PREDICTION_POINTS: usize = 10;

/// Index layout and bounds of an observation vector (float32).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObservationLayout {
    pub config: ObservationConfig,
}

/// `(name, low, high, unit)` of the kinematic entries.
pub const KINEMATIC_ENTRIES: [(&str, f32, f32, &str); KINEMATICS] = [
    ("ego_y", -10.0, 30.0, "m"),
    ("ego_psi", -3.1416, 3.1416, "rad"),
    ("ego_v", 0.0, 80.0, "m/s"),
    ("ego_y_ref", 0.0, 30.0, "m"),
    ("other_dx", -200.0, 200.0, "m"),
    ("other_dy", -40.0, 40.0, "m"),
    ("other_psi", -3.1416, 3.1416, "rad"),
    ("other_v", 0.0, 80.0, "m/s"),
];

impl ObservationLayout {
    pub fn len(&self) -> usize {
        KINEMATICS + if self.config.history { 2 * HISTORY_POINTS } else { 0 } + if self.config.prediction { 2 * PREDICTION_POINTS } else { 0 }
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// Per-entry lower and upper bounds.
    pub fn bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let mut lo: Vec<f32> = KINEMATIC_ENTRIES.iter().map(|e| e.1).collect();
        let mut hi: Vec<f32> = KINEMATIC_ENTRIES.iter().map(|e| e.2).collect();
        let relative = self.len() - KINEMATICS;
        for i in 0..relative {
            let (l, h) = if i % 2 == 0 { (-200.0, 200.0) } else { (-40.0, 40.0) };
            lo.push(l);
            hi.push(h);
        }
        (lo, hi)
    }

    /// Entry names (for documentation and `info`).
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = KINEMATIC_ENTRIES.iter().map(|e| e.0.to_string()).collect();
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
        let mut obs = Vec::with_capacity(self.len());
        obs.extend([ego.y, ego.psi, ego.v, ego_y_ref, other.x - ego.x, other.y - ego.y, other.psi, other.v].map(|v| v as f32));
        let relative = |obs: &mut Vec<f32>, points: &[[f64; 2]]| {
            for p in points {
                obs.extend([(p[0] - ego.x) as f32, (p[1] - ego.y) as f32]);
            }
        };
        if self.config.history {
            let start = other_history.len().saturating_sub(HISTORY_POINTS);
            relative(&mut obs, &other_history[start..]);
        }
        if self.config.prediction {
            relative(&mut obs, &prediction.unwrap_or(&[])[..PREDICTION_POINTS.min(prediction.map_or(0, |p| p.len()))]);
        }
        obs.resize(self.len(), 0.0);
        let (lo, hi) = self.bounds();
        for ((v, l), h) in obs.iter_mut().zip(&lo).zip(&hi) {
            *v = if v.is_finite() { v.clamp(*l, *h) } else { 0.0 };
        }
        obs
    }

    pub const PREDICTION_POINTS: usize = PREDICTION_POINTS;
}
