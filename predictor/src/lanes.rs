//! The lane layout: where the lane centres and road edges are, and the accepted range of both. It is the
//! environment's road too (`env::Road`), so lane geometry is defined once for every crate.

use serde::{Deserialize, Serialize};

use crate::error::PredictorError;

/// Most lanes of a road (a highway has a handful; the bound keeps every per-lane loop small).
pub const MAX_LANES: usize = 10;
/// Widest accepted lane, metres (the paper's is 5.25; real lanes are 2.5-5.5).
pub const MAX_LANE_WIDTH_M: f64 = 20.0;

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
    /// The one range check of a road's lanes (the environment's road uses it too); the error names the
    /// field within the layout (`lane_count` or `lane_width`) and the accepted range.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if self.lane_count == 0 || self.lane_count > MAX_LANES {
            return Err(("lane_count", format!("must be in 1..={MAX_LANES}, got {}", self.lane_count)));
        }
        if !(self.lane_width.is_finite() && self.lane_width > 0.0 && self.lane_width <= MAX_LANE_WIDTH_M) {
            return Err((
                "lane_width",
                format!("must be a number in (0, {MAX_LANE_WIDTH_M}] metres, got {}", self.lane_width),
            ));
        }
        Ok(())
    }

    pub fn validate(&self) -> Result<(), PredictorError> {
        self.check().map_err(|(field, reason)| PredictorError::invalid(format!("lanes.{field}"), reason))
    }

    /// Every lane's centre, lowest first, metres.
    pub fn centers(&self) -> Vec<f64> {
        (0..self.lane_count).map(|lane| self.lane_center(lane)).collect()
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

    /// Whether every corner of a footprint (`[x, y]` points) is on the road.
    pub fn contains(&self, corners: &[[f64; 2]; 4]) -> bool {
        corners.iter().all(|c| c[1] >= 0.0 && c[1] <= self.width())
    }

    /// `y` moved onto the road (`[0, width]`): the nearest plausible lateral position, metres.
    pub fn clamp_to_road(&self, y: f64) -> f64 {
        y.clamp(0.0, self.width())
    }
}
