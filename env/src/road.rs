//! The road: the predictor crate's lane layout (one definition of lanes, centres, edges and their limits
//! for every crate), with its range check reported in the environment's terms.

pub use predictor::LaneLayout as Road;

use crate::error::EnvError;

/// The road's range check ([`Road::check`]), fields named under `road` (e.g. `road.lane_width`).
pub fn validate_road(road: &Road) -> Result<(), EnvError> {
    road.check().map_err(|(field, reason)| EnvError::config(format!("road.{field}"), reason))
}
