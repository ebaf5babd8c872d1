//! The `lanechange` command line (and the `lanechange-train` trainer, feature `train`): subcommands,
//! figures and progress bars.

pub mod commands;
pub mod npz;
pub mod plot;
pub mod progress;
#[cfg(feature = "train")]
pub mod training;
pub mod training_data;
