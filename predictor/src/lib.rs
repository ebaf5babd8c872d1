//! # lanechange-predictor
//!
//! Predicts where the target vehicle (TV) will be at the ego MPC's future steps from what the ego vehicle
//! can observe: the TV's recent positions and its current heading and speed. Every predictor implements
//! [`TrajectoryPredictor`], so the ego MPC can be evaluated with any of them:
//!
//! - [`ConstantVelocity`]: the conventional method the paper argues against,
//! - [`Oracle`]: the TV's true future, an upper bound for evaluation,
//! - [`GruPredictor`]: the paper's learned predictor, inferred in pure Rust from a safetensors file.
//!
//! [`dataset`] builds the paper's training data (Sec. III-A) and our augmented set; training with tch
//! lives behind the `train` feature.

mod constant_velocity;
pub mod dataset;
mod error;
pub mod evaluation;
mod gru;
mod lanes;
mod oracle;
#[cfg(feature = "train")]
pub mod train;
mod traits;

pub use constant_velocity::ConstantVelocity;
pub use error::{ErrorOrigin, PredictorError};
pub use gru::{
    resample, Architecture, GruConfig, GruPredictor, GruWeights, KernelPath, TrainingDataRecord, CONFIG_KEY,
    MAX_HIDDEN, POOL_SPLIT_MIN_PREDICTIONS, TRAINING_DATA_KEY,
};
pub use lanes::{LaneLayout, MAX_LANES, MAX_LANE_WIDTH_M};
pub use oracle::Oracle;
pub use traits::{PredictionRequest, TrajectoryPredictor};
