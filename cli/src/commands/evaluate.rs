use clap::Args;
use env::{BatchSimulation, DriverKind, SimConfig, Simulation, Trajectory};
use serde::Serialize;

use crate::progress;

#[derive(Args)]
pub struct EvaluateArgs {
    /// EV driver: mpc, gru_mpc, cv_mpc, oracle_mpc, scripted, constant_speed.
    #[arg(long, default_value = "gru_mpc")]
    ev: DriverKind,
    /// TV driver: mpc, gru_mpc, cv_mpc, oracle_mpc, scripted, constant_speed.
    #[arg(long, default_value = "mpc")]
    tv: DriverKind,
    /// Number of seeded randomised episodes (seeds seed, seed + 1, ...).
    #[arg(long, default_value_t = 100)]
    episodes: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Control periods per episode (50 = 10 s).
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Summary over episodes.
#[derive(Debug, Serialize)]
pub struct EvaluationSummary {
    pub ev_driver: String,
    pub tv_driver: String,
    pub episodes: usize,
    pub collision_rate: f64,
    pub off_road_rate: f64,
    pub mean_min_ellipse_value: f64,
    pub worst_min_ellipse_value: f64,
    pub mean_min_rectangle_distance_m: f64,
    pub worst_min_rectangle_distance_m: f64,
    pub mean_ev_speed_m_s: f64,
    pub mean_ev_solve_time_us: f64,
    pub p99_ev_solve_time_us: f64,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

pub fn summarise(trajectories: &[Trajectory]) -> EvaluationSummary {
    let n = trajectories.len().max(1) as f64;
    let mut solve_times: Vec<f64> =
        trajectories.iter().flat_map(|t| t.ev_mpc.iter().flatten().map(|s| s.solve_time_us)).collect();
    solve_times.sort_by(f64::total_cmp);
    let p99 = solve_times.get(((solve_times.len() as f64 * 0.99).ceil() as usize).saturating_sub(1)).copied().unwrap_or(f64::NAN);
    EvaluationSummary {
        ev_driver: trajectories.first().map_or_else(String::new, |t| t.ev_driver.clone()),
        tv_driver: trajectories.first().map_or_else(String::new, |t| t.tv_driver.clone()),
        episodes: trajectories.len(),
        collision_rate: trajectories.iter().filter(|t| t.collision).count() as f64 / n,
        off_road_rate: trajectories.iter().filter(|t| t.off_road).count() as f64 / n,
        mean_min_ellipse_value: mean(trajectories.iter().map(|t| t.min_ellipse_value)),
        worst_min_ellipse_value: trajectories.iter().map(|t| t.min_ellipse_value).fold(f64::INFINITY, f64::min),
        mean_min_rectangle_distance_m: mean(trajectories.iter().map(|t| t.min_rectangle_distance)),
        worst_min_rectangle_distance_m: trajectories.iter().map(|t| t.min_rectangle_distance).fold(f64::INFINITY, f64::min),
        mean_ev_speed_m_s: mean(trajectories.iter().flat_map(|t| t.ev_states.iter().map(|s| s.v))),
        mean_ev_solve_time_us: mean(solve_times.iter().copied()),
        p99_ev_solve_time_us: p99,
    }
}

pub fn run(args: EvaluateArgs) -> anyhow::Result<()> {
    let config = SimConfig::default();
    let chunk = 16usize;
    let mut batch = BatchSimulation::from_fn(chunk, |_| Simulation::with_drivers(config.clone(), args.ev, args.tv))?;
    let bar = progress::bar(args.episodes, "episodes");
    let mut trajectories = Vec::with_capacity(args.episodes as usize);
    let seeds: Vec<u64> = (0..args.episodes).map(|i| args.seed + i).collect();
    for seeds in seeds.chunks(chunk) {
        if seeds.len() < batch.len() {
            batch = BatchSimulation::from_fn(seeds.len(), |_| Simulation::with_drivers(config.clone(), args.ev, args.tv))?;
        }
        for t in batch.rollout(seeds, args.steps)? {
            trajectories.push(t?);
        }
        bar.inc(seeds.len() as u64);
    }
    bar.finish_and_clear();
    let summary = summarise(&trajectories);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{} episodes of {} steps, EV {} vs TV {} (seeds {}..{})", summary.episodes, args.steps, summary.ev_driver, summary.tv_driver, args.seed, args.seed + args.episodes);
        println!("  collision rate         {:.3}", summary.collision_rate);
        println!("  off-road rate          {:.3}", summary.off_road_rate);
        println!("  min ellipse value      mean {:.3}, worst {:.3}", summary.mean_min_ellipse_value, summary.worst_min_ellipse_value);
        println!("  min rectangle distance mean {:.3} m, worst {:.3} m", summary.mean_min_rectangle_distance_m, summary.worst_min_rectangle_distance_m);
        println!("  mean EV speed          {:.2} m/s", summary.mean_ev_speed_m_s);
        println!("  EV MPC solve time      mean {:.0} us, p99 {:.0} us", summary.mean_ev_solve_time_us, summary.p99_ev_solve_time_us);
    }
    Ok(())
}
