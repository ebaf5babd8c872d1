//! Trajectory data for the GRU predictor (paper Sec. III-A): lane-change paths, their segmentation into
//! history/future windows, calibration, and the seeded train/test split.

mod augmented;
mod paths;
mod windows;

pub use augmented::{augmented_trajectories, AugmentationConfig};
pub use paths::{lane_change_lateral, LaneChangePath};
pub use windows::{Calibration, Dataset, ManoeuvreTrajectory, Split, WindowSpec};

use crate::lanes::LaneLayout;

/// Spacing of every trajectory in the data sets, seconds (paper: 0.1).
pub const SAMPLE_DT_S: f64 = 0.1;

/// The paper's data set: 301 lane-change paths (v = 10..40 m/s in steps of 0.1) of 81 points, 22 windows
/// of 60 points each, calibrated on the splitting point, shuffled with `seed` and split 6:4
/// (3973 train / 2649 test).
pub fn paper_dataset(seed: u64) -> Split {
    let paths: Vec<Vec<[f64; 2]>> = paper_paths().iter().map(LaneChangePath::points).collect();
    Dataset::from_trajectories(&paths, WindowSpec::paper(), Calibration::SplittingPointX, LaneLayout::default())
        .split(0.6, seed)
}

/// The paper's 301 paths: bottom lane (y = 2.625 m) to middle lane (y = 7.875 m), 2 s + 4 s + 2 s.
pub fn paper_paths() -> Vec<LaneChangePath> {
    (0..=300).map(|i| LaneChangePath::paper(10.0 + 0.1 * i as f64)).collect()
}
