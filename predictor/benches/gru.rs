//! Pure-Rust GRU inference of the shipped model: one prediction, and 64 at once.

use criterion::{criterion_group, criterion_main, Criterion};
use predictor::{GruPredictor, KernelPath, LaneLayout};
use std::hint::black_box;

fn bench_gru(c: &mut Criterion) {
    let gru = GruPredictor::shipped();
    let histories: Vec<Vec<[f64; 2]>> =
        (0..64).map(|b| (0..30).map(|i| [i as f64 * (1.5 + 0.01 * b as f64), 2.625]).collect()).collect();
    // The shipped model reads the road (the paper's 3 lanes of 5.25 m), as in the environment.
    let road = LaneLayout::default();
    let one = [histories[0].as_slice()];
    let all: Vec<&[[f64; 2]]> = histories.iter().map(|h| h.as_slice()).collect();
    // Every kernel path this CPU runs, side by side.
    for path in KernelPath::available() {
        let gru = gru.clone().with_kernel_path(path).expect("an available path");
        let name = path.as_str();
        c.bench_function(&format!("gru_predict_batch1_{name}"), |b| {
            b.iter(|| gru.predict_batch(black_box(&one), Some(&road)).unwrap())
        });
        c.bench_function(&format!("gru_predict_batch64_{name}"), |b| {
            b.iter(|| gru.predict_batch(black_box(&all), Some(&road)).unwrap())
        });
    }
}

criterion_group!(benches, bench_gru);
criterion_main!(benches);
