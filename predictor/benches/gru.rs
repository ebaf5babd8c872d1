//! Pure-Rust GRU inference of the shipped model: one prediction, and 64 at once.

use criterion::{criterion_group, criterion_main, Criterion};
use predictor::{GruPredictor, LaneLayout};
use std::hint::black_box;

fn bench_gru(c: &mut Criterion) {
    let gru = GruPredictor::shipped();
    let histories: Vec<Vec<[f64; 2]>> =
        (0..64).map(|b| (0..30).map(|i| [i as f64 * (1.5 + 0.01 * b as f64), 2.625]).collect()).collect();
    // The shipped model reads the road (the paper's 3 lanes of 5.25 m), as in the environment.
    let road = LaneLayout::default();
    let one = [histories[0].as_slice()];
    c.bench_function("gru_predict_batch1", |b| b.iter(|| gru.predict_batch(black_box(&one), Some(&road)).unwrap()));
    let all: Vec<&[[f64; 2]]> = histories.iter().map(|h| h.as_slice()).collect();
    c.bench_function("gru_predict_batch64", |b| b.iter(|| gru.predict_batch(black_box(&all), Some(&road)).unwrap()));
}

criterion_group!(benches, bench_gru);
criterion_main!(benches);
