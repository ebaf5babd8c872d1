//! The road: a straight highway of parallel lanes, and which lane a lateral position is in.

use predictor::LaneLayout;
use serde::{Deserialize, Serialize};

use crate::error::EnvError;

/// Widest accepted lane, metres (the paper's is 5.25; real lanes are 2.5-5.5).
pub const MAX_LANE_WIDTH_M: f64 = 20.0;

/// A straight highway with parallel lanes; lane 0 is the rightmost (lowest `y`), `y = 0` its outer edge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Road {
    /// Number of lanes. Paper: 3.
    pub lane_count: usize,
    /// Lane width, metres. Paper: 5.25.
    pub lane_width: f64,
}

impl Default for Road {
    fn default() -> Self {
        let paper = LaneLayout::default();
        Self { lane_count: paper.lane_count, lane_width: paper.lane_width }
    }
}

impl Road {
    pub fn validate(&self) -> Result<(), EnvError> {
        if self.lane_count == 0 || self.lane_count > 10 {
            return Err(EnvError::config("road.lane_count", format!("must be in 1..=10, got {}", self.lane_count)));
        }
        if !(self.lane_width.is_finite() && self.lane_width > 0.0 && self.lane_width <= MAX_LANE_WIDTH_M) {
            return Err(EnvError::config(
                "road.lane_width",
                format!("must be a number in (0, {MAX_LANE_WIDTH_M}] metres, got {}", self.lane_width),
            ));
        }
        Ok(())
    }

    /// The lane geometry, as predictors read it (the one definition of lane centres and edges).
    pub fn lanes(&self) -> LaneLayout {
        LaneLayout { lane_count: self.lane_count, lane_width: self.lane_width }
    }

    /// Total width, metres.
    pub fn width(&self) -> f64 {
        self.lanes().width()
    }

    /// Lateral position of the centre of `lane`, metres (lane 0: 2.625 with the paper's road).
    pub fn lane_center(&self, lane: usize) -> f64 {
        self.lanes().lane_center(lane)
    }

    /// Lane containing lateral position `y` (clamped to the road).
    pub fn lane_of(&self, y: f64) -> usize {
        self.lanes().lane_of(y)
    }

    /// Whether every corner of a footprint is on the road.
    pub fn contains(&self, corners: &[[f64; 2]; 4]) -> bool {
        corners.iter().all(|c| c[1] >= 0.0 && c[1] <= self.width())
    }
}
