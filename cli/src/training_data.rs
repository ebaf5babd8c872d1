//! The predictor's training data sets by name: the paper's, the synthetic augmented set, and the shipped
//! model's closed-loop set. Built without libtorch, so `lanechange dataset` and the tests can regenerate
//! a model's data and compare its fingerprint with the one stored in the model.

use clap::ValueEnum;
use controller::MpcConfig;
use env::{record_tv_trajectories, SimConfig};
use predictor::dataset::{
    augmented_trajectories, paper_dataset, paper_paths, AugmentationConfig, Calibration, Dataset, ManoeuvreTrajectory,
    Split, WindowSpec,
};
use predictor::LaneLayout;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DataChoice {
    /// The paper's 301 lane-change paths (3973 train / 2649 test).
    Paper,
    /// Synthetic lane changes between any adjacent lanes, lane keeping and speed changes, the paper's
    /// paths, and TV-MPC trajectories from their first turning point (the first shipped model's data).
    Augmented,
    /// The shipped model's data: whole closed-loop TV-MPC episodes (every window 0.1 s apart: lane
    /// keeping, the manoeuvre's first instants, settling), plus the synthetic set and the paper's paths
    /// for breadth; split by trajectory, so no test window overlaps a training window.
    ClosedLoop,
}

/// Scenario seeds of the recorded TV-MPC episodes start here (training) and at twice this (test): far
/// from every seed range the evaluations report (0..499, 10000..10499).
const RECORDING_SEED_BASE: u64 = 1_000_000;

/// Control periods recorded per closed-loop episode (10 s at 0.2 s).
const RECORDED_STEPS: usize = 50;

/// The data set `choice` for a model calibrated with `calibration`, split with `seed`.
pub fn training_split(choice: DataChoice, calibration: Calibration, seed: u64) -> anyhow::Result<Split> {
    let paper_spec = WindowSpec::paper();
    let lanes = LaneLayout::default();
    Ok(match choice {
        DataChoice::Paper => {
            let s = paper_dataset(seed);
            if calibration == s.train.calibration {
                s
            } else {
                // Same paths, windows and shuffle; only the calibration differs.
                let paths: Vec<Vec<[f64; 2]>> = paper_paths().iter().map(|p| p.points()).collect();
                Dataset::from_trajectories(&paths, paper_spec, calibration, lanes).split(0.6, seed)
            }
        }
        DataChoice::Augmented => augmented_split(calibration, seed)?,
        DataChoice::ClosedLoop => closed_loop_split(calibration, seed)?,
    })
}

/// Synthetic trajectories and the paper's paths (points 0.1 s apart; none has an onset its windows hide).
fn synthetic_trajectories(seed: u64) -> Vec<Vec<[f64; 2]>> {
    let mut trajectories = augmented_trajectories(&AugmentationConfig { seed, ..AugmentationConfig::default() });
    trajectories.extend(paper_paths().iter().map(|p| p.points()));
    trajectories
}

/// The first shipped model's data: windows 0.2 s apart, shuffled and split 6:4 by window.
fn augmented_split(calibration: Calibration, seed: u64) -> anyhow::Result<Split> {
    let spec = WindowSpec { stride: 2, ..WindowSpec::paper() };
    let mut data = Dataset::from_trajectories(&synthetic_trajectories(seed), spec, calibration, LaneLayout::default());
    let sim = SimConfig::default();
    for (tv_mpc, episodes) in [(MpcConfig::paper(), 300), (MpcConfig::comfort(), 100)] {
        for t in record_tv_trajectories(&sim, &tv_mpc, episodes, RECORDED_STEPS, 10_000 + seed)? {
            // From the first turning point on, as that model saw them.
            let start = t.onset_index.map_or(0, |onset| (onset + 1).saturating_sub(spec.history));
            data.add_trajectory(&t.points[start..], None);
        }
    }
    Ok(data.split(0.6, seed))
}

/// TV-MPC episodes of both TV presets (the paper's aggressive one and comfort) in the default scenario
/// randomisation, from `seed_base`. (Wider scenarios, TV speeds 10-35 m/s and onsets within 4 s, made the
/// closed loop worse at the same network size: see docs/predictor.md.)
fn tv_mpc_episodes(episodes_per_preset: [usize; 2], seed_base: u64) -> anyhow::Result<Vec<ManoeuvreTrajectory>> {
    let sim = SimConfig::default();
    let mut out = Vec::new();
    for (tv_mpc, episodes, offset) in
        [(MpcConfig::paper(), episodes_per_preset[0], 0), (MpcConfig::comfort(), episodes_per_preset[1], 500_000)]
    {
        out.extend(record_tv_trajectories(&sim, &tv_mpc, episodes, RECORDED_STEPS, seed_base + offset)?);
    }
    Ok(out)
}

/// The shipped model's data (see [`DataChoice::ClosedLoop`]): training episodes and test episodes come
/// from disjoint scenario seeds; the synthetic trajectories are shuffled and split 6:4 by trajectory.
fn closed_loop_split(calibration: Calibration, seed: u64) -> anyhow::Result<Split> {
    let spec = WindowSpec::paper();
    let lanes = LaneLayout::default();
    let mut synthetic = synthetic_trajectories(seed);
    synthetic.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    let synthetic_train = synthetic.len() * 6 / 10;
    let mut train = Dataset::empty(spec, calibration, lanes);
    let mut test = Dataset::empty(spec, calibration, lanes);
    for t in &synthetic[..synthetic_train] {
        train.add_trajectory(t, None);
    }
    for t in &synthetic[synthetic_train..] {
        test.add_trajectory(t, None);
    }
    for t in tv_mpc_episodes([600, 200], RECORDING_SEED_BASE + seed)? {
        train.add_trajectory(&t.points, t.onset_index);
    }
    for t in tv_mpc_episodes([200, 100], 2 * RECORDING_SEED_BASE + seed)? {
        test.add_trajectory(&t.points, t.onset_index);
    }
    Ok(Split { train, test })
}
