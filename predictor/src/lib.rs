//! # lanechange-predictor
//!
//! Predicts where the target vehicle (TV) will be at the ego MPC's future steps from what the ego vehicle
//! can observe: the TV's recent positions and its current heading and speed. Every predictor implements
//! [`TrajectoryPredictor`], so the ego MPC can be evaluated with any of them:
//!
//! - [`ConstantVelocity`]: the conventional method the paper argues against,
//! - [`Oracle`]: the TV's true future, an upper bound for evaluation.

mod constant_velocity;
mod error;
mod oracle;
mod traits;

pub use constant_velocity::ConstantVelocity;
pub use error::PredictorError;
pub use oracle::Oracle;
pub use traits::{PredictionRequest, TrajectoryPredictor};
