//! One MPC call (data update + solve) for the EV (with safety) and the TV (without), N = 10, with each QP
//! backend in the same run, over a short closed-loop sequence (so warm starts see realistic changes).

use controller::{ControlInput, Mpc, MpcConfig, MpcRequest, QpBackendKind, VehicleState};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

/// The TV's centre at the next 10 control steps after `t0` seconds: a cut-in from the right lane.
fn merging_tv(t0: f64) -> Vec<[f64; 2]> {
    (1..=10)
        .map(|k| {
            let t = t0 + 0.2 * k as f64;
            [36.0 + 18.0 * t, 2.625 + 5.25 * ((t - 0.4) / 1.2).clamp(0.0, 1.0)]
        })
        .collect()
}

fn bench_mpc(c: &mut Criterion) {
    let sequence: Vec<(VehicleState, Vec<[f64; 2]>)> = (0..10)
        .map(|i| (VehicleState::new(28.0 + 3.9 * i as f64, 7.875, 0.0, 19.5), merging_tv(0.2 * i as f64)))
        .collect();
    for backend in [QpBackendKind::Condensed, QpBackendKind::Clarabel] {
        let mut config = MpcConfig::default();
        config.solver.backend = backend;
        let mut ev_mpc = Mpc::new(config.clone()).unwrap();
        let mut i = 0;
        c.bench_function(&format!("mpc_ev_with_safety_{}", backend.as_str()), |b| {
            b.iter(|| {
                let (state, tv) = &sequence[i % sequence.len()];
                i += 1;
                ev_mpc.solve(black_box(&MpcRequest::new(*state, 7.875, 20.0).with_tv_positions(tv))).unwrap()
            })
        });
        let mut tv_mpc = Mpc::new(config).unwrap();
        let tv_state = VehicleState::new(36.0, 2.625, 0.0, 18.0);
        c.bench_function(&format!("mpc_tv_lane_change_{}", backend.as_str()), |b| {
            b.iter(|| {
                tv_mpc
                    .solve(black_box(&MpcRequest::new(tv_state, 7.875, 20.0).with_previous_input(ControlInput::ZERO)))
                    .unwrap()
            })
        });
    }
}

criterion_group!(benches, bench_mpc);
criterion_main!(benches);
