//! The process's rayon pool, which batches, evaluations and GRU batches run on: one worker per CPU the
//! process may use, each pinned to a CPU of its own unless `LANECHANGE_PIN_THREADS=0` (or
//! `RAYON_NUM_THREADS` asks for another count, which rayon then gets unpinned).
//!
//! Why pin: a batch step hands half its environments to a worker that has slept since the last step.
//! A Linux scheduler may queue that worker behind the busy thread on the waker's CPU instead of on the
//! idle one, and the step then runs on one core until the load balancer moves it; pinned, the worker
//! can only wake on its own CPU (docs/benchmarks.md, "Thread placement"). EnvPool offers the same
//! binding (`thread_affinity_offset`).
//!
//! What pinning costs: threads a worker starts inherit its one-CPU mask (a Python predictor's own
//! thread pool, run from a parallel evaluation, stays on that worker's CPU), and several processes
//! sharing the CPUs pin their workers alike, so the scheduler cannot move one off a CPU another
//! process keeps busy. Such set-ups run with `LANECHANGE_PIN_THREADS=0`, or with `taskset` giving each
//! process CPUs of its own, within which it is pinned.

use std::sync::OnceLock;

use predictor::POOL_SPLIT_MIN_PREDICTIONS;

use crate::error::EnvError;

/// The environment variable that turns pinning off (`0`) or on (`1`, the default).
pub const PIN_THREADS_VARIABLE: &str = "LANECHANGE_PIN_THREADS";

/// How the pool's workers were placed: the outcome of [`configure_global_pool`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ThreadPlacement {
    /// Worker `i` runs only on `cpus[i % cpus.len()]` (the CPUs this process may use, in order).
    Pinned { cpus: Vec<usize> },
    /// The scheduler places the workers: pinning turned off, one CPU, a thread count other than one
    /// per allowed CPU (`RAYON_NUM_THREADS`, a cgroup CPU quota), not Linux, or the global pool was built
    /// before this module was asked.
    Free,
}

/// Why the pool cannot serve this process.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PoolError {
    /// `LANECHANGE_PIN_THREADS` is neither `0` nor `1`.
    #[error("environment variable {PIN_THREADS_VARIABLE} must be 0 or 1, got {value:?}")]
    InvalidSetting { value: String },
    /// This process was forked from the one that built the pool, whose threads a fork does not copy.
    #[error(
        "this process was forked from process {built_in} after that one had started its thread pool, whose \
         threads a fork does not copy: parallel work here would wait for them forever. Fork before the \
         first parallel work (a batch of {POOL_MIN_ENVS} or more environments, an evaluation of several \
         episodes, a batch of {POOL_SPLIT_MIN_PREDICTIONS} or more predictions), or start a new process \
         rather than a fork"
    )]
    Forked { built_in: u32 },
}

/// The smallest vector environment that steps on the pool (smaller ones step on the calling thread).
pub const POOL_MIN_ENVS: usize = 16;

/// Builds rayon's global pool once per process, pinned as the module doc says, and returns how its
/// workers are placed (the same answer on every later call). Entry points call it just before their
/// first parallel work, not at start-up: a pool's threads do not survive a `fork`, and a process forked
/// from one that only imported the module must still be able to build its own. In a process forked
/// after the build it is [`PoolError::Forked`] (rather than parallel work that would never end); an
/// invalid `LANECHANGE_PIN_THREADS` is [`PoolError::InvalidSetting`], given again by every later call.
/// A GRU batch run before any entry point (the predictor crate alone) builds rayon's default pool
/// instead.
pub fn configure_global_pool() -> Result<ThreadPlacement, PoolError> {
    global_placement().cloned()
}

/// [`configure_global_pool`] by reference: what every batch step asks, so it allocates nothing.
fn global_placement() -> Result<&'static ThreadPlacement, PoolError> {
    static PLACEMENT: OnceLock<(u32, Result<ThreadPlacement, PoolError>)> = OnceLock::new();
    let (built_in, outcome) = PLACEMENT.get_or_init(|| (std::process::id(), build_global_pool()));
    if *built_in != std::process::id() {
        return Err(PoolError::Forked { built_in: *built_in });
    }
    outcome.as_ref().map_err(Clone::clone)
}

fn build_global_pool() -> Result<ThreadPlacement, PoolError> {
    let pin = match std::env::var(PIN_THREADS_VARIABLE).as_deref() {
        Err(_) | Ok("1") => true,
        Ok("0") => false,
        Ok(other) => return Err(PoolError::InvalidSetting { value: other.to_owned() }),
    };
    let cpus = allowed_cpus();
    if pin
        && one_worker_per_cpu(&cpus)
        && pinned_pool_builder(cpus.clone()).num_threads(cpus.len()).build_global().is_ok()
    {
        return Ok(ThreadPlacement::Pinned { cpus });
    }
    // Pinning off, one CPU, another count, or a pool built before: rayon's defaults.
    Ok(ThreadPlacement::Free)
}

/// Whether [`configure_global_pool`] pins by default in this process.
pub fn pins_by_default() -> bool {
    one_worker_per_cpu(&allowed_cpus())
}

/// Whether the pool would have one worker per CPU of `cpus`, and more than one: pinned only then, as
/// fewer workers (a cgroup quota, or `RAYON_NUM_THREADS=1` in each of several processes) would all sit
/// on the first CPUs and more would share CPUs the scheduler could have balanced.
fn one_worker_per_cpu(cpus: &[usize]) -> bool {
    cpus.len() > 1 && rayon_thread_count() == cpus.len()
}

/// Rayon's own count: `RAYON_NUM_THREADS`, else the available parallelism (which also counts a cgroup
/// CPU quota).
fn rayon_thread_count() -> usize {
    rayon_threads_variable().or_else(|| std::thread::available_parallelism().ok().map(usize::from)).unwrap_or(1)
}

/// [`configure_global_pool`]'s verdict, allocating nothing, for parallel work of `items` items that
/// reaches the pool only from `pool_min` items on (rayon splits no smaller work). Smaller work asks too,
/// as rayon's iterators build a default (unpinned) global pool at their first use even when they do not
/// split; but in a process forked after the pool was built it goes on, on the calling thread, where
/// larger work is refused.
pub fn check_pool_for(items: usize, pool_min: usize) -> Result<(), PoolError> {
    match global_placement() {
        Err(PoolError::Forked { .. }) if items < pool_min => Ok(()),
        outcome => outcome.map(|_| ()),
    }
}

/// [`check_pool_for`] as this crate's error.
pub(crate) fn ensure_pool_for(items: usize, pool_min: usize) -> Result<(), EnvError> {
    check_pool_for(items, pool_min).map_err(EnvError::ThreadPool)
}

/// The thread count `RAYON_NUM_THREADS` asks rayon's pools for (unset, unparsable or 0: none).
fn rayon_threads_variable() -> Option<usize> {
    std::env::var("RAYON_NUM_THREADS").ok()?.parse().ok().filter(|&n| n > 0)
}

/// A pool builder whose worker `i` runs only on `cpus[i % cpus.len()]` (all CPUs when `cpus` is empty);
/// the thread count is the builder's to set (rayon's default: `RAYON_NUM_THREADS`, else one per CPU).
pub fn pinned_pool_builder(cpus: Vec<usize>) -> rayon::ThreadPoolBuilder {
    rayon::ThreadPoolBuilder::new().start_handler(move |worker| {
        if !cpus.is_empty() {
            pin_current_thread(cpus[worker % cpus.len()]);
        }
    })
}

/// The CPUs this process may run on (its affinity mask, which `taskset` and cgroup cpusets narrow), in
/// increasing order; empty where the platform does not say.
#[cfg(target_os = "linux")]
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: `cpu_set_t` is plain data, zeroed is its empty set; `sched_getaffinity` writes at most
    // `size_of::<cpu_set_t>()` bytes into it, and `CPU_ISSET` reads it within `CPU_SETSIZE`.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize).filter(|&cpu| libc::CPU_ISSET(cpu, &set)).collect()
    }
}

#[cfg(not(target_os = "linux"))]
pub fn allowed_cpus() -> Vec<usize> {
    Vec::new()
}

/// Restricts the calling thread to `cpu`; a refusal (a CPU taken away since) leaves it free.
#[cfg(target_os = "linux")]
fn pin_current_thread(cpu: usize) {
    // SAFETY: as in `allowed_cpus`; `cpu` came from the affinity mask, so it is below `CPU_SETSIZE`.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

#[cfg(not(target_os = "linux"))]
fn pin_current_thread(_cpu: usize) {}
