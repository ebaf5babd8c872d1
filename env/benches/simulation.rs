//! One 0.2 s simulation step with the TV driven by its MPC and a fixed EV input.

use criterion::{criterion_group, criterion_main, Criterion};
use env::{ControlInput, DriverKind, SimConfig, Simulation};

fn bench_step(c: &mut Criterion) {
    let mut sim = Simulation::with_drivers(SimConfig::default(), DriverKind::External, DriverKind::Mpc).unwrap();
    let mut episode = 0;
    sim.reset(Some(episode)).unwrap();
    c.bench_function("sim_step_tv_mpc", |b| {
        b.iter(|| {
            if sim.is_terminated() || sim.steps_taken() >= 50 {
                episode += 1;
                sim.reset(Some(episode)).unwrap();
            }
            sim.step(Some(ControlInput::ZERO), None).unwrap()
        })
    });
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
