//! The batch step allocates nothing once its buffers exist: a counting global allocator around steps of
//! a 16-environment batch with continuous actions against the TV's MPC, in both autoreset modes, on a
//! pool of one thread and of two (the counter is global, so the workers' allocations count; this binary
//! runs without libtest's harness). A reset and the step after it may allocate, and so may a step that meets a problem
//! shape or an episode length for the first time; replaying episodes the buffers have seen allocates
//! nothing.

#[path = "../../controller/tests/support/counting_allocator.rs"]
mod counting_allocator;

use counting_allocator::allocations_of;
use env::agent::{AgentEnvConfig, AutoresetMode, BatchAgentEnv};
use env::DriverRegistry;

/// Run without libtest's harness (`harness = false` in Cargo.toml): a panic fails the binary.
fn main() {
    // A batch asks for the process's pool (`env::threads`) before its parallel work, and the pool's
    // workers allocate on their own threads as they start: built here, and waited for, before anything
    // is counted.
    env::threads::configure_global_pool().expect("no thread-pool variable set");
    rayon::broadcast(|_| ());
    a_batch_step_allocates_nothing_once_its_buffers_have_seen_the_episode();
    println!("test a_batch_step_allocates_nothing_once_its_buffers_have_seen_the_episode ... ok");
}

fn a_batch_step_allocates_nothing_once_its_buffers_have_seen_the_episode() {
    const ENVS: usize = 16;
    let config = AgentEnvConfig { max_episode_steps: 40, ..AgentEnvConfig::default() };
    let seeds: Vec<u64> = (0..ENVS as u64).collect();
    // Speeding up or slowing down a little in lane, differently per environment.
    let actions: Vec<[f64; 2]> = (0..ENVS).map(|i| [0.1 - 0.01 * i as f64, 0.0]).collect();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
        for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
            let mut batch = BatchAgentEnv::new(&config, ENVS, mode, &[DriverRegistry::new()]).expect("a valid config");
            // The first pass sizes the solvers' and the episode record's buffers; the second replays the
            // same episodes and must allocate nothing outside resets.
            for pass in 0..2 {
                batch.reset(Some(&seeds)).expect("valid seeds");
                // The steps are taken from inside the pool, as a pool's caller does in the evaluation
                // runner: a call from outside queues a job in rayon's injector, which allocates one block
                // per 63 calls (not the batch's doing).
                let quiet_steps = pool.install(|| {
                    let mut quiet_steps = 0;
                    for step in 0..config.max_episode_steps {
                        let (out, allocations) = allocations_of(|| batch.step(&actions));
                        let out = out.expect("valid actions");
                        let reset = match mode {
                            AutoresetMode::NextStep => out.infos.iter().any(Option::is_none),
                            AutoresetMode::SameStep => (0..ENVS).any(|i| out.final_observation(i).is_some()),
                        };
                        if step == 0 {
                            // A reset's first step re-sizes what the reset dropped (the MPC's previous plan).
                            assert!(allocations > 0, "the counter counts");
                        } else if pass == 1 && !reset {
                            assert_eq!(allocations, 0, "{threads} threads, {mode:?}, step {step}");
                            quiet_steps += 1;
                        }
                    }
                    quiet_steps
                });
                assert!(pass == 0 || quiet_steps >= 35, "{threads} threads, {mode:?}: {quiet_steps} steps checked");
            }
        }
    }
}
