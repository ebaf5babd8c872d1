//! The lane layout a predictor may read: where the lane centres and road edges are. The environment's road
//! is built on it (`env::Road` derefs to it), so lane geometry is defined once for every crate.

use serde::{Deserialize, Serialize};

use crate::error::PredictorError;

/// A straight road of parallel lanes of equal width; lane 0 is the lowest `y`, `y = 0` its outer edge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaneLayout {
    /// Number of lanes. Paper: 3.
    pub lane_count: usize,
    /// Lane width, metres. Paper: 5.25.
    pub lane_width: f64,
}

impl Default for LaneLayout {
    /// The paper's road: 3 lanes of 5.25 m.
    fn default() -> Self {
        Self { lane_count: 3, lane_width: 5.25 }
    }
}

impl LaneLayout {
    pub fn validate(&self) -> Result<(), PredictorError> {
        if self.lane_count == 0 || self.lane_count > 1000 {
            return Err(PredictorError::invalid(
                "lanes.lane_count",
                format!("must be in 1..=1000, got {}", self.lane_count),
            ));
        }
        if !(self.lane_width.is_finite() && self.lane_width > 0.0) {
            return Err(PredictorError::invalid(
                "lanes.lane_width",
                format!("must be finite and > 0 metres, got {}", self.lane_width),
            ));
        }
        Ok(())
    }

    /// Total width, metres.
    pub fn width(&self) -> f64 {
        self.lane_count as f64 * self.lane_width
    }

    /// Lateral position of the centre of `lane`, metres (lane 0: 2.625 on the paper's road).
    pub fn lane_center(&self, lane: usize) -> f64 {
        (lane as f64 + 0.5) * self.lane_width
    }

    /// Lane containing lateral position `y` (clamped to the road).
    pub fn lane_of(&self, y: f64) -> usize {
        ((y / self.lane_width).floor().max(0.0) as usize).min(self.lane_count.saturating_sub(1))
    }

    /// Centre of the lane containing `y`, metres.
    pub fn center_of_lane_at(&self, y: f64) -> f64 {
        self.lane_center(self.lane_of(y))
    }

    /// `y` moved onto the road (`[0, width]`): the nearest plausible lateral position, metres.
    pub fn clamp_to_road(&self, y: f64) -> f64 {
        y.clamp(0.0, self.width())
    }
}
