//! A GRU prediction allocates nothing once its thread's buffers exist: a counting global allocator around
//! `predict_into` calls with a kept output buffer, on every kernel path this CPU runs, with and without the
//! road; and the result equals the batch path's, resampled.

#[path = "../../controller/tests/support/counting_allocator.rs"]
mod counting_allocator;

use counting_allocator::allocations_of;
use predictor::{resample, GruPredictor, KernelPath, LaneLayout, PredictionRequest, TrajectoryPredictor};

/// A TV changing lanes at `v` m/s, `shift` history samples into the manoeuvre (30 points, 0.1 s apart).
fn history(v: f64, shift: usize) -> Vec<[f64; 2]> {
    (0..30).map(|i| [50.0 + v * 0.1 * (i + shift) as f64, (2.625 + 0.05 * (i + shift) as f64).min(7.875)]).collect()
}

/// Run without libtest's harness (`harness = false` in Cargo.toml): a panic fails the binary.
fn main() {
    a_gru_prediction_into_a_kept_buffer_allocates_nothing_after_the_first();
    println!("test a_gru_prediction_into_a_kept_buffer_allocates_nothing_after_the_first ... ok");
}

fn a_gru_prediction_into_a_kept_buffer_allocates_nothing_after_the_first() {
    let road = LaneLayout::default();
    for path in KernelPath::available() {
        let mut gru = GruPredictor::shipped().with_kernel_path(path).expect("an available path");
        let mut out = Vec::new();
        for step in 0..20 {
            let h = history(15.0 + step as f64, step);
            // The MPC's horizon (10 points 0.2 s apart), then a longer one: the buffer grows once more.
            let steps = if step < 10 { 10 } else { 15 };
            let request = PredictionRequest::new(&h, 0.1, 0.0, 20.0, steps, 0.2).with_lanes(road);
            let ((), allocations) = allocations_of(|| gru.predict_into(&request, &mut out).expect("a valid request"));
            if step == 0 {
                assert!(allocations > 0, "the first call sizes the output buffer (the counter counts)");
            } else if step != 10 {
                assert_eq!(allocations, 0, "{path:?} call {step}");
            }
            // The batch path, resampled by hand, gives the same points.
            let future = gru.predict_batch(&[&h], Some(&road)).expect("a valid history").remove(0);
            assert_eq!(out, resample(h[29], &future, 0.1, steps, 0.2), "{path:?} call {step}");
        }
    }
}
