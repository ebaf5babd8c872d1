//! Training windows cut from trajectories, their calibration and the seeded train/test split.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::lanes::LaneLayout;

/// How a window's coordinates are shifted before training and prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Calibration {
    /// The paper's: subtract the splitting point's `x` (first future point) from every `x`; `y` stays
    /// absolute. At run time the splitting point is estimated one step ahead at the observed velocity.
    SplittingPointX,
    /// Ours: subtract the last observed point (`x` and `y`) from every point, which needs no estimate at
    /// run time and makes the model independent of the lane the TV drives in.
    LastObservedXy,
}

impl Calibration {
    /// The offset subtracted from every point of a window whose history is `history`, given the first
    /// future point when it is known (training) or `None` (run time: estimated from the history).
    pub fn origin(&self, history: &[[f64; 2]], first_future: Option<[f64; 2]>) -> [f64; 2] {
        let last = history[history.len() - 1];
        match self {
            Self::LastObservedXy => last,
            Self::SplittingPointX => {
                let x_s = first_future.map(|p| p[0]).unwrap_or_else(|| {
                    let prev = if history.len() >= 2 { history[history.len() - 2] } else { last };
                    2.0 * last[0] - prev[0]
                });
                [x_s, 0.0]
            }
        }
    }
}

/// Window lengths in points (0.1 s apart).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WindowSpec {
    /// History points `M` (paper: 30).
    pub history: usize,
    /// Future points (paper: 30).
    pub future: usize,
    /// Distance between window starts, points (paper: 1, every start).
    pub stride: usize,
}

impl WindowSpec {
    pub fn paper() -> Self {
        Self { history: 30, future: 30, stride: 1 }
    }

    pub fn len(&self) -> usize {
        self.history + self.future
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Calibrated samples, stored flat for training: sample `i`'s history is
/// `histories[i * history * 2 .. (i + 1) * history * 2]` as `x0, y0, x1, y1, ...` in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    pub spec: WindowSpec,
    pub calibration: Calibration,
    /// The road every trajectory was driven on.
    pub lanes: LaneLayout,
    pub histories: Vec<f32>,
    pub futures: Vec<f32>,
    /// Per sample: the centre of the lane the last history point is in, in the calibrated frame (metres),
    /// for road-aware models.
    pub lane_centers: Vec<f32>,
}

/// A trajectory (points 0.1 s apart) and the index of its first point off the straight line of a
/// manoeuvre, if it has one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManoeuvreTrajectory {
    pub points: Vec<[f64; 2]>,
    pub onset_index: Option<usize>,
}

/// A seeded train/test split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Split {
    pub train: Dataset,
    pub test: Dataset,
}

impl Dataset {
    pub fn empty(spec: WindowSpec, calibration: Calibration, lanes: LaneLayout) -> Self {
        Self { spec, calibration, lanes, histories: Vec::new(), futures: Vec::new(), lane_centers: Vec::new() }
    }

    /// Every window of every trajectory (points 0.1 s apart, driven on `lanes`); a trajectory of `n`
    /// points gives `(n - window) / stride + 1` windows (22 for the paper's 81-point paths).
    pub fn from_trajectories(
        trajectories: &[Vec<[f64; 2]>],
        spec: WindowSpec,
        calibration: Calibration,
        lanes: LaneLayout,
    ) -> Self {
        let mut data = Self::empty(spec, calibration, lanes);
        for t in trajectories {
            data.add_trajectory(t, None);
        }
        data
    }

    /// Adds the windows of `points` (0.1 s apart). With `onset_index` (the first point off the straight
    /// line of a manoeuvre) the windows whose future contains the onset but whose history does not are
    /// left out: no model can predict a manoeuvre nothing has shown yet, and training on them would teach
    /// it to see lane changes in every straight history.
    pub fn add_trajectory(&mut self, points: &[[f64; 2]], onset_index: Option<usize>) {
        let w = self.spec.len();
        if points.len() < w {
            return;
        }
        for start in (0..=points.len() - w).step_by(self.spec.stride.max(1)) {
            let last_history = start + self.spec.history - 1;
            if onset_index.is_some_and(|onset| last_history < onset && onset < start + w) {
                continue;
            }
            let window = &points[start..start + w];
            let (history, future) = window.split_at(self.spec.history);
            let origin = self.calibration.origin(history, Some(future[0]));
            for p in history {
                self.histories.extend([(p[0] - origin[0]) as f32, (p[1] - origin[1]) as f32]);
            }
            for p in future {
                self.futures.extend([(p[0] - origin[0]) as f32, (p[1] - origin[1]) as f32]);
            }
            let last_y = history[self.spec.history - 1][1];
            self.lane_centers.push((self.lanes.center_of_lane_at(last_y) - origin[1]) as f32);
        }
    }

    /// SHA-256 of the samples (spec, calibration, road and every value's bytes), hex: a training set's
    /// fingerprint, stored in a trained model's metadata so a later regeneration can be checked.
    pub fn digest(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut hash = Sha256::new();
        let header = serde_json::to_string(&(self.spec, self.calibration, self.lanes)).expect("plain data serialises");
        hash.update(header.as_bytes());
        for values in [&self.histories, &self.futures, &self.lane_centers] {
            hash.update((values.len() as u64).to_le_bytes());
            for v in values.iter() {
                hash.update(v.to_le_bytes());
            }
        }
        hash.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.histories.len() / (2 * self.spec.history.max(1))
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn history(&self, i: usize) -> &[f32] {
        let n = 2 * self.spec.history;
        &self.histories[i * n..(i + 1) * n]
    }

    pub fn future(&self, i: usize) -> &[f32] {
        let n = 2 * self.spec.future;
        &self.futures[i * n..(i + 1) * n]
    }

    /// The samples at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Self {
        let mut out = Self::empty(self.spec, self.calibration, self.lanes);
        for &i in indices {
            out.histories.extend_from_slice(self.history(i));
            out.futures.extend_from_slice(self.future(i));
            out.lane_centers.push(self.lane_centers[i]);
        }
        out
    }

    /// Appends another data set with the same layout.
    pub fn extend(&mut self, other: &Dataset) {
        assert_eq!(
            (self.spec, self.calibration, self.lanes),
            (other.spec, other.calibration, other.lanes),
            "data sets with different layouts"
        );
        self.histories.extend_from_slice(&other.histories);
        self.futures.extend_from_slice(&other.futures);
        self.lane_centers.extend_from_slice(&other.lane_centers);
    }

    /// Shuffles with a seeded RNG and puts the first `floor(train_fraction * len)` samples in `train`
    /// (paper: 6:4, 6622 -> 3973 / 2649).
    pub fn split(&self, train_fraction: f64, seed: u64) -> Split {
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        let n_train = (train_fraction * self.len() as f64).floor() as usize;
        Split { train: self.select(&order[..n_train]), test: self.select(&order[n_train..]) }
    }
}
