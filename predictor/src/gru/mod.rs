//! The GRU trajectory predictor: network definitions, pure-Rust inference and weight files.

mod config;
mod kernels;
mod layers;
mod network;
mod pair_kernels;
mod predictor;
mod weights;

pub use config::{constant_velocity_extension, Architecture, GruConfig, MAX_HIDDEN};
pub use kernels::KernelPath;
pub use predictor::{resample, GruPredictor, POOL_SPLIT_MIN_PREDICTIONS};
pub use weights::{GruWeights, TrainingDataRecord, CONFIG_KEY, TRAINING_DATA_KEY};
