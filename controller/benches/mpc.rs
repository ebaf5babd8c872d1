//! One MPC call (data update + clarabel solve) for the EV (with safety) and the TV (without), N = 10.

use controller::{Mpc, MpcConfig, MpcRequest, VehicleState};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn bench_mpc(c: &mut Criterion) {
    let ev = VehicleState::new(28.0, 7.875, 0.0, 20.0);
    let tv_state = VehicleState::new(36.0, 2.625, 0.0, 18.0);
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [36.0 + 3.6 * k as f64, (2.625 + 0.8 * k as f64).min(7.875)]).collect();

    let mut ev_mpc = Mpc::new(MpcConfig::default()).unwrap();
    c.bench_function("mpc_ev_with_safety", |b| {
        b.iter(|| ev_mpc.solve(black_box(&MpcRequest::new(ev, 7.875, 20.0).with_tv_positions(&tv))).unwrap())
    });
    let mut tv_mpc = Mpc::new(MpcConfig::default()).unwrap();
    c.bench_function("mpc_tv_lane_change", |b| {
        b.iter(|| tv_mpc.solve(black_box(&MpcRequest::new(tv_state, 7.875, 20.0))).unwrap())
    });
}

criterion_group!(benches, bench_mpc);
criterion_main!(benches);
