//! A full rollout with a driver of your own: a cautious EV that keeps its lane and brakes whenever the TV
//! is ahead within a time gap, against the paper's lane-changing TV-MPC.
//!
//! Run with `cargo run --release -p lanechange-env --example custom_driver`.

use env::{
    rollout, ControlInput, Driver, DriverContext, DriverDecision, DriverKind, DrivingTask, EnvError, Road, Role,
    Scenario, SimConfig, Simulation,
};

/// Keeps the lane centre with a PD steering law and brakes if the TV is ahead closer than `time_gap_s`.
#[derive(Clone)]
struct CautiousDriver {
    time_gap_s: f64,
    lane_y: f64,
    reference_speed: f64,
}

impl Driver for CautiousDriver {
    fn name(&self) -> &str {
        "cautious"
    }

    fn reset(&mut self, task: &DrivingTask, road: &Road) {
        self.lane_y = road.lane_center(task.lane);
        self.reference_speed = task.reference_speed;
    }

    fn act(&mut self, ctx: &DriverContext<'_>) -> Result<DriverDecision, EnvError> {
        let gap = ctx.other.x - ctx.own.x;
        let lateral = (ctx.other.y - ctx.own.y).abs();
        let threatening = gap > 0.0 && gap < self.time_gap_s * ctx.own.v.max(1.0) && lateral < 4.0;
        let accel = if threatening { -6.0 } else { 0.5 * (self.reference_speed - ctx.own.v) };
        let steer = (-0.04 * (ctx.own.y - self.lane_y) - 0.8 * ctx.own.psi).clamp(-0.1, 0.1);
        Ok(DriverDecision::input(ControlInput::new(accel, steer)))
    }

    fn clone_box(&self) -> Box<dyn Driver> {
        Box::new(self.clone())
    }
}

fn main() -> Result<(), EnvError> {
    let config = SimConfig::default();
    let tv = DriverKind::Mpc.build(&config, Role::Tv)?;
    let ev = CautiousDriver { time_gap_s: 1.0, lane_y: 0.0, reference_speed: 20.0 };
    let mut sim = Simulation::new(config, Some(Box::new(ev)), tv)?;
    sim.reset_to(Scenario::paper())?;
    let trajectory = rollout(&mut sim, 25)?;
    println!("step   EV x [m]  EV v [m/s]   TV y [m]   distance [m]");
    for (k, (ev, tv)) in trajectory.ev_states.iter().zip(&trajectory.tv_states).enumerate() {
        println!("{k:4} {:10.2} {:11.2} {:10.2} {:14.2}", ev.x, ev.v, tv.y, trajectory.distances_m[k]);
    }
    println!("collision: {}, min distance {:.2} m", trajectory.collision, trajectory.min_distance_m);
    Ok(())
}
