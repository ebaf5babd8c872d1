//! The MPC call allocates nothing once its buffers exist: a counting global allocator around warm
//! closed-loop calls of both problem shapes (with and without the safety constraint), and around the
//! calls of a copy made mid-way.

#[path = "support/counting_allocator.rs"]
mod counting_allocator;

use controller::{Mpc, MpcConfig, MpcRequest, MpcSolution, VehicleState};
use counting_allocator::allocations_of;

/// A TV cutting in ahead of the EV from the right lane, `step` control periods into the manoeuvre.
fn cut_in(step: usize) -> Vec<[f64; 2]> {
    (1..=10)
        .map(|k| [36.0 + 0.8 * step as f64 + 3.6 * k as f64, (2.625 + 0.8 * (k + step) as f64).min(7.875)])
        .collect()
}

/// Run without libtest's harness (`harness = false` in Cargo.toml): a panic fails the binary.
fn main() {
    a_closed_loop_of_mpc_calls_allocates_nothing_after_the_first();
    println!("test a_closed_loop_of_mpc_calls_allocates_nothing_after_the_first ... ok");
}

fn a_closed_loop_of_mpc_calls_allocates_nothing_after_the_first() {
    let mut mpc = Mpc::new(MpcConfig::default()).unwrap();
    // The same calls through `solve` (a fresh solution each time): the reused buffers hold no stale values.
    let mut twin = mpc.clone();
    let mut solution = MpcSolution::default();
    let mut ev = VehicleState::new(28.0, 7.875, 0.0, 20.0);
    let mut iterations = Vec::new();
    for step in 0..40 {
        // Lane keeping without a TV every fifth call: both problem shapes, warm and cold.
        let tv = cut_in(step);
        let request = MpcRequest::new(ev, 7.875, 20.0);
        let request = if step % 5 == 4 { request } else { request.with_tv_positions(&tv) };
        let ((), allocations) = allocations_of(|| mpc.solve_into(&request, &mut solution).unwrap());
        if step >= 5 {
            assert_eq!(allocations, 0, "call {step} ({} solver iterations)", solution.iterations);
        }
        if step % 4 == 2 {
            // A copy (an environment snapshot's controllers) sizes its call scratch in its first calls,
            // like a new controller; its solvers' buffers keep their capacity, so from its fifth call on
            // it allocates nothing either, however far its working sets grow.
            let mut copy = mpc.clone();
            let mut copy_solution = solution.clone();
            for later in step + 1..step + 20 {
                let tv = cut_in(later);
                let request = MpcRequest::new(ev, 7.875, 20.0).with_tv_positions(&tv);
                let ((), allocations) = allocations_of(|| copy.solve_into(&request, &mut copy_solution).unwrap());
                if later >= step + 5 {
                    assert_eq!(allocations, 0, "the copy's call {later}");
                }
            }
        }
        let fresh = twin.solve(&request).unwrap();
        assert_eq!(MpcSolution { solve_time_us: 0.0, ..fresh }, MpcSolution { solve_time_us: 0.0, ..solution.clone() });
        iterations.push(solution.iterations);
        ev = solution.states[1];
    }
    // The loop reaches calls of many dual active-set iterations (factor updates, removals).
    assert!(iterations.iter().any(|&i| i >= 20), "{iterations:?}");
}
