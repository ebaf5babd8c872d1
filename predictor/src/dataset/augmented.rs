//! Synthetic trajectories beyond the paper's single manoeuvre, for the shipped model: lane changes up and
//! down between any adjacent lanes with 3-6 s manoeuvres, lane keeping, and speed changes.

use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::SAMPLE_DT_S;
use crate::lanes::LaneLayout;

/// Ranges of the synthetic trajectories (uniform draws).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentationConfig {
    /// Number of trajectories.
    pub count: usize,
    /// Fraction of them that keep their lane.
    pub lane_keeping_fraction: f64,
    /// Lane centres, metres (default: the paper's 3 lanes of 5.25 m).
    pub lane_centres: Vec<f64>,
    /// Initial speed range, metres per second.
    pub speed: [f64; 2],
    /// Constant acceleration range, metres per second squared (speed is kept >= 2 m/s).
    pub accel: [f64; 2],
    /// Range of the straight part before the manoeuvre, seconds. Kept below the 3 s of history (as the
    /// paper's 2 s) so every window's history contains the manoeuvre's onset when its future does (an
    /// onset that no history shows cannot be predicted, by any model); up to 2.8 s, so that histories
    /// that have seen only the first 0.1 s of a manoeuvre occur too.
    pub stage1: [f64; 2],
    /// Range of the manoeuvre's duration (stage II), seconds.
    pub stage2: [f64; 2],
    /// Range of the straight part after the manoeuvre, seconds.
    pub stage3: [f64; 2],
    pub seed: u64,
}

impl Default for AugmentationConfig {
    fn default() -> Self {
        Self {
            count: 1200,
            lane_keeping_fraction: 0.2,
            lane_centres: LaneLayout::default().centers(),
            speed: [10.0, 40.0],
            accel: [-2.5, 2.0],
            stage1: [0.5, 2.8],
            stage2: [3.0, 6.0],
            stage3: [2.0, 4.0],
            seed: 1,
        }
    }
}

fn uniform(rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

/// Trajectories sampled every 0.1 s. A lane change follows the paper's cubic in time,
/// `y = y0 + (yT - y0)(3 s^2 - 2 s^3)`, `s = (t - t1) / T2` (the paper's cubic in `x` at constant speed).
pub fn augmented_trajectories(config: &AugmentationConfig) -> Vec<Vec<[f64; 2]>> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let lanes = &config.lane_centres;
    (0..config.count)
        .map(|_| {
            let from = rng.random_range(0..lanes.len());
            let keeps = lanes.len() < 2 || rng.random_bool(config.lane_keeping_fraction.clamp(0.0, 1.0));
            let to = if keeps {
                from
            } else if from == 0 {
                1
            } else if from + 1 == lanes.len() || rng.random_bool(0.5) {
                from - 1
            } else {
                from + 1
            };
            let (t1, t2, t3) =
                (uniform(&mut rng, config.stage1), uniform(&mut rng, config.stage2), uniform(&mut rng, config.stage3));
            let v0 = uniform(&mut rng, config.speed);
            let accel = uniform(&mut rng, config.accel);
            let n = ((t1 + t2 + t3) / SAMPLE_DT_S).round() as usize + 1;
            let (y0, y_target) = (lanes[from], lanes[to]);
            let (mut x, mut v) = (0.0, v0);
            (0..n)
                .map(|i| {
                    let t = i as f64 * SAMPLE_DT_S;
                    if i > 0 {
                        let v_next = (v + accel * SAMPLE_DT_S).max(2.0);
                        x += 0.5 * (v + v_next) * SAMPLE_DT_S;
                        v = v_next;
                    }
                    let s = ((t - t1) / t2).clamp(0.0, 1.0);
                    [x, y0 + (y_target - y0) * (3.0 * s * s - 2.0 * s * s * s)]
                })
                .collect()
        })
        .collect()
}
