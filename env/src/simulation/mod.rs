//! The two-vehicle simulation: both vehicles' drivers act on the same snapshot, then the nonlinear
//! bicycle plant is integrated with RK4 over the control period with the inputs held constant.

use controller::{BicycleModel, ControlInput, HeldSteering, MpcConfig, VehicleState};
use nalgebra::Vector4;
use predictor::PredictionRequest;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::SimConfig;
use crate::drivers::{Driver, DriverContext, DriverDecision, DriverKind, DriverName, DriverRegistry, MpcStats};
use crate::error::EnvError;
use crate::geometry::{rectangle_distance, rectangles_overlap};
use crate::scenario::Scenario;
use look_ahead::{LookAhead, Requester};

mod look_ahead;
mod snapshot;
pub use snapshot::{RngState, SimulationSnapshot, VehicleSnapshot};

/// Which vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The ego vehicle.
    Ev,
    /// The target vehicle.
    Tv,
}

impl Role {
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Ev => "ev",
            Self::Tv => "tv",
        }
    }

    /// The other vehicle.
    pub fn other(&self) -> Role {
        match self {
            Self::Ev => Self::Tv,
            Self::Tv => Self::Ev,
        }
    }
}

/// Everything that happened in one control period.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Control periods completed since reset.
    pub step: usize,
    /// Time after the step, seconds.
    pub time_s: f64,
    pub ev_state: VehicleState,
    pub tv_state: VehicleState,
    /// Inputs applied during the step (after clipping to the input limits).
    pub ev_input: ControlInput,
    pub tv_input: ControlInput,
    pub ev_mpc: Option<MpcStats>,
    pub tv_mpc: Option<MpcStats>,
    /// The EV driver's prediction of the TV's positions at the next control periods (if it predicts).
    pub ev_prediction_of_tv: Option<Vec<[f64; 2]>>,
    /// The TV driver's prediction of the EV (if it predicts).
    pub tv_prediction_of_ev: Option<Vec<[f64; 2]>>,
    /// The footprints overlapped at some RK4 sub-step of this period.
    pub collision: bool,
    pub ev_off_road: bool,
    pub tv_off_road: bool,
    /// Ellipse value `e` of the EV's centre around the TV after the step (dimensionless; `< 1` inside).
    pub ellipse_value: f64,
    /// Distance between the footprints after the step, metres.
    #[serde(alias = "rectangle_distance")]
    pub distance_m: f64,
    /// Collision or a vehicle off the road: the episode is over.
    pub terminated: bool,
}

#[derive(Clone)]
struct Vehicle {
    role: Role,
    state: VehicleState,
    driver: Option<Box<dyn Driver>>,
    /// Positions `history_dt_s` apart, oldest first, last = current.
    history: Vec<[f64; 2]>,
    last_input: ControlInput,
}

impl Vehicle {
    fn new(role: Role, driver: Option<Box<dyn Driver>>) -> Self {
        Self { role, state: VehicleState::default(), driver, history: Vec::new(), last_input: ControlInput::ZERO }
    }

    fn driver_name(&self) -> &str {
        self.driver.as_deref().map_or("external", |d| d.name())
    }

    fn history_slice(&self) -> &[[f64; 2]] {
        &self.history
    }

    fn record_position(&mut self) {
        self.history.rotate_left(1);
        if let Some(last) = self.history.last_mut() {
            *last = self.state.position();
        }
    }
}

/// Whether placing the vehicles at a scenario's start begins a new episode or restores a snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EpisodeStart {
    New,
    Restored,
}

/// Two vehicles on a straight highway (SPEC sections 1-3, 7). A clone continues like the original: its
/// drivers are copies in the same state ([`Driver::clone_box`]).
#[derive(Clone)]
pub struct Simulation {
    config: SimConfig,
    ev: Vehicle,
    tv: Vehicle,
    scenario: Option<Scenario>,
    time_s: f64,
    steps_taken: usize,
    terminated: bool,
    rng: ChaCha8Rng,
    /// The TV's look-ahead for an EV driver that reads its true future, kept for the next control
    /// period (never part of a snapshot: it only saves work, see [`LookAhead::reuse_or_run`]).
    tv_look_ahead: Option<LookAhead>,
}

impl Simulation {
    /// `None` for a vehicle means its actions come from the caller at every `step`.
    pub fn new(
        config: SimConfig,
        ev_driver: Option<Box<dyn Driver>>,
        tv_driver: Option<Box<dyn Driver>>,
    ) -> Result<Self, EnvError> {
        config.validate()?;
        check_pairing(ev_driver.as_deref(), tv_driver.as_deref(), config.control_period_s)?;
        Ok(Self {
            config,
            ev: Vehicle::new(Role::Ev, ev_driver),
            tv: Vehicle::new(Role::Tv, tv_driver),
            scenario: None,
            time_s: 0.0,
            steps_taken: 0,
            terminated: false,
            rng: ChaCha8Rng::seed_from_u64(0),
            tv_look_ahead: None,
        })
    }

    /// Builds both built-in drivers with the config's MPC settings.
    pub fn with_drivers(config: SimConfig, ev: DriverKind, tv: DriverKind) -> Result<Self, EnvError> {
        Self::with_named_drivers(config, &ev.into(), &tv.into(), &DriverRegistry::new())
    }

    /// Builds both drivers by name, built in or from `registry`.
    pub fn with_named_drivers(
        config: SimConfig,
        ev: &DriverName,
        tv: &DriverName,
        registry: &DriverRegistry,
    ) -> Result<Self, EnvError> {
        config.validate()?;
        let ev_driver = registry.build("ev_driver", ev, &config, Role::Ev)?;
        let tv_driver = registry.build("tv_driver", tv, &config, Role::Tv)?;
        Self::new(config, ev_driver, tv_driver)
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Makes the unseeded resets of a simulation not yet seeded draw from random stream `stream` of seed 0
    /// (ChaCha8's independent streams): the simulations of a batch reset without seeds play different
    /// episodes, stream 0 being a single simulation's.
    pub(crate) fn use_random_stream(&mut self, stream: u64) {
        self.rng.set_stream(stream);
    }

    /// Starts a randomised episode. With a seed the random generator is re-seeded first (same seed, same
    /// episode); without one the generator continues from its state.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<&Scenario, EnvError> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let scenario = self.config.scenario.sample(
            &self.config.road,
            self.config.footprint.length,
            self.config.control_period_s,
            &mut self.rng,
        );
        self.reset_to(scenario)
    }

    /// Starts an episode from a given scenario (e.g. [`Scenario::paper`]).
    pub fn reset_to(&mut self, scenario: Scenario) -> Result<&Scenario, EnvError> {
        self.place(scenario, EpisodeStart::New)
    }

    /// Puts the vehicles at `scenario`'s start and resets their drivers to its tasks; a new episode also
    /// [starts](Driver::start_episode) the drivers' episode, a restored one does not (its drivers' memory
    /// is the snapshot's).
    fn place(&mut self, scenario: Scenario, start: EpisodeStart) -> Result<&Scenario, EnvError> {
        scenario.validate(&self.config.road)?;
        let road = self.config.road;
        let (len, dt) = (self.config.history_len, self.config.history_dt_s);
        for (vehicle, start, task) in
            [(&mut self.ev, scenario.ev_start, &scenario.ev_task), (&mut self.tv, scenario.tv_start, &scenario.tv_task)]
        {
            vehicle.state = start;
            vehicle.last_input = ControlInput::ZERO;
            // Before the episode the vehicle drove straight at constant speed.
            vehicle.history = (0..len).map(|i| start.constant_speed_position(-((len - 1 - i) as f64) * dt)).collect();
            if let Some(d) = vehicle.driver.as_mut() {
                d.reset(task, &road);
            }
        }
        self.time_s = 0.0;
        self.steps_taken = 0;
        self.terminated = false;
        self.tv_look_ahead = None;
        if start == EpisodeStart::New {
            let started = [&mut self.ev, &mut self.tv]
                .into_iter()
                .filter_map(|vehicle| vehicle.driver.as_deref_mut())
                .try_for_each(|d| d.start_episode());
            if let Err(e) = started {
                self.abandon_episode();
                return Err(e);
            }
        }
        Ok(self.scenario.insert(scenario))
    }

    /// Leaves the episode half started by a failed reset: stepping waits for the next reset, and a
    /// snapshot holds the random generator alone (as before the first reset).
    pub fn abandon_episode(&mut self) {
        self.scenario = None;
        self.tv_look_ahead = None;
    }

    /// Advances one control period. `None` lets the vehicle's driver act; an externally driven vehicle
    /// needs an input. Inputs are clipped to the vehicle's MPC input bounds; non-finite inputs are
    /// rejected without changing the simulation.
    pub fn step(
        &mut self,
        ev_input: Option<ControlInput>,
        tv_input: Option<ControlInput>,
    ) -> Result<StepRecord, EnvError> {
        if self.scenario.is_none() {
            return Err(EnvError::State(
                "call reset before step (no episode has started, or the last reset failed)".into(),
            ));
        }
        if self.terminated {
            return Err(EnvError::State("the episode has terminated (collision or off-road); call reset".into()));
        }
        for (role, input, has_driver) in
            [(Role::Ev, ev_input, self.ev.driver.is_some()), (Role::Tv, tv_input, self.tv.driver.is_some())]
        {
            match input {
                Some(u) if !u.is_finite() => {
                    return Err(EnvError::InvalidAction {
                        vehicle: role.as_str().into(),
                        reason: format!("input must be finite, got {u:?}"),
                    })
                }
                None if !has_driver => {
                    return Err(EnvError::InvalidAction {
                        vehicle: role.as_str().into(),
                        reason: "the vehicle has no driver (external), so an input is required".into(),
                    })
                }
                _ => {}
            }
        }
        let ev_decision = self.decide(Role::Ev, ev_input)?;
        let tv_decision = self.decide(Role::Tv, tv_input)?;
        if tv_input.is_some() {
            // The TV's driver did not act, so a copy of it in a kept look-ahead is a period ahead of it.
            self.tv_look_ahead = None;
        }
        let ev_u = clip(ev_decision.input, &self.config.ev_mpc);
        let tv_u = clip(tv_decision.input, &self.config.tv_mpc);

        let substeps = self.config.substeps_per_period();
        let per_sample = self.config.substeps_per_history_sample();
        let h = self.config.integration_step_s;
        let model = self.config.vehicle;
        let footprint = self.config.footprint;
        let mut ev = self.ev.state.to_vector();
        let mut tv = self.tv.state.to_vector();
        let mut collision = false;
        let (ev_steering, tv_steering) = (model.held_steering(ev_u.steer), model.held_steering(tv_u.steer));
        for i in 1..=substeps {
            ev = plant_step(&model, &ev, ev_u.accel, &ev_steering, h);
            tv = plant_step(&model, &tv, tv_u.accel, &tv_steering, h);
            let (evs, tvs) = (VehicleState::from_vector(&ev), VehicleState::from_vector(&tv));
            collision |= rectangles_overlap(&footprint.corners(&evs), &footprint.corners(&tvs));
            if i % per_sample == 0 {
                self.ev.state = evs;
                self.tv.state = tvs;
                self.ev.record_position();
                self.tv.record_position();
            }
        }
        self.ev.state = VehicleState::from_vector(&ev);
        self.tv.state = VehicleState::from_vector(&tv);
        self.ev.last_input = ev_u;
        self.tv.last_input = tv_u;
        self.time_s = (self.steps_taken + 1) as f64 * self.config.control_period_s;
        self.steps_taken += 1;

        let ev_corners = footprint.corners(&self.ev.state);
        let tv_corners = footprint.corners(&self.tv.state);
        let ev_off_road = !self.config.road.contains(&ev_corners);
        let tv_off_road = !self.config.road.contains(&tv_corners);
        self.terminated = collision || ev_off_road || tv_off_road;
        Ok(StepRecord {
            step: self.steps_taken,
            time_s: self.time_s,
            ev_state: self.ev.state,
            tv_state: self.tv.state,
            ev_input: ev_u,
            tv_input: tv_u,
            ev_mpc: ev_decision.mpc,
            tv_mpc: tv_decision.mpc,
            ev_prediction_of_tv: ev_decision.predicted_other,
            tv_prediction_of_ev: tv_decision.predicted_other,
            collision,
            ev_off_road,
            tv_off_road,
            ellipse_value: self.ellipse_value(),
            distance_m: rectangle_distance(&ev_corners, &tv_corners),
            terminated: self.terminated,
        })
    }

    fn decide(&mut self, role: Role, external: Option<ControlInput>) -> Result<DriverDecision, EnvError> {
        if let Some(u) = external {
            return Ok(DriverDecision::input(u));
        }
        let mut driver =
            self.vehicle_mut(role).driver.take().expect("checked in step: a vehicle without input has a driver");
        let decision = if role == Role::Ev && driver.other_future_steps() > 0 {
            self.act_on_tv_look_ahead(driver.as_mut())
        } else {
            self.consult(role, driver.as_mut())
        };
        self.vehicle_mut(role).driver = Some(driver);
        decision
    }

    /// `consult` for the EV's own driver when it reads the TV's true future, keeping the TV's look-ahead
    /// for the next period. Only the EV's: it acts first, so the TV's driver has not yet acted in this
    /// period and its look-ahead's first period is the one the TV then drives.
    fn act_on_tv_look_ahead(&mut self, driver: &mut dyn Driver) -> Result<DriverDecision, EnvError> {
        let kept = self.tv_look_ahead.take();
        let requester = self.requester(Role::Ev);
        let look_ahead = LookAhead::reuse_or_run(kept, &self.config, &self.tv, requester, driver.other_future_steps())
            .map_err(|e| simulated_ahead_for(e, Role::Ev, driver))?;
        let future = look_ahead.as_ref().map(LookAhead::positions);
        let decision = driver.act(&self.context(Role::Ev, future.as_deref())).and_then(|d| usable(d, driver));
        self.tv_look_ahead = look_ahead;
        decision
    }

    /// `role`'s vehicle as a look-ahead of the other one freezes it, and the clock.
    fn requester(&self, role: Role) -> Requester<'_> {
        let own = self.vehicle(role);
        Requester { state: own.state, history: own.history_slice(), steps_taken: self.steps_taken, time_s: self.time_s }
    }

    /// What `driver` would do for `role`'s vehicle now, from the same observations a vehicle's own
    /// driver gets (used for baseline policies that drive an agent's vehicle).
    pub fn consult(&self, role: Role, driver: &mut dyn Driver) -> Result<DriverDecision, EnvError> {
        let future_steps = driver.other_future_steps();
        let future = if future_steps > 0 {
            let (_, other) = self.own_and_other(role);
            LookAhead::run(&self.config, other, self.requester(role), future_steps)
                .map_err(|e| simulated_ahead_for(e, role, driver))?
                .map(|l| l.positions())
        } else {
            None
        };
        driver.act(&self.context(role, future.as_deref())).and_then(|d| usable(d, driver))
    }

    /// The request `role`'s driver would put to its predictor if the simulation stepped now
    /// ([`Driver::prediction_request`]), for answering many simulations' requests in one batched call;
    /// `None` without an episode under way or such a driver.
    pub fn prediction_request(&self, role: Role) -> Option<PredictionRequest<'_>> {
        if self.scenario.is_none() || self.terminated {
            return None;
        }
        self.vehicle(role).driver.as_deref()?.prediction_request(&self.context(role, None))
    }

    /// Hands `role`'s driver the answer to its [`prediction_request`](Self::prediction_request) for the
    /// next step ([`Driver::supply_prediction`]).
    pub fn supply_prediction(&mut self, role: Role, positions: Vec<[f64; 2]>) -> Result<(), EnvError> {
        let mut driver = self
            .vehicle_mut(role)
            .driver
            .take()
            .ok_or_else(|| EnvError::State(format!("the {} has no driver to take a prediction", role.as_str())))?;
        let supplied = driver.supply_prediction(&self.context(role, None), positions);
        self.vehicle_mut(role).driver = Some(driver);
        supplied
    }

    fn own_and_other(&self, role: Role) -> (&Vehicle, &Vehicle) {
        match role {
            Role::Ev => (&self.ev, &self.tv),
            Role::Tv => (&self.tv, &self.ev),
        }
    }

    /// What `role`'s driver observes now.
    fn context<'a>(&'a self, role: Role, other_future: Option<&'a [[f64; 2]]>) -> DriverContext<'a> {
        let (own, other) = self.own_and_other(role);
        DriverContext {
            time_s: self.time_s,
            own: own.state,
            other: other.state,
            other_history: other.history_slice(),
            own_history: own.history_slice(),
            history_dt_s: self.config.history_dt_s,
            other_future,
            previous_input: own.last_input,
            road: &self.config.road,
        }
    }

    /// Ellipse value of the EV's centre around the TV (EV MPC's ellipse).
    pub fn ellipse_value(&self) -> f64 {
        self.config.ev_mpc.safety.ellipse.value(self.ev.state.position(), self.tv.state.position())
    }

    pub fn state(&self, role: Role) -> VehicleState {
        self.vehicle(role).state
    }

    /// Positions `history_dt_s` apart, oldest first, last = current.
    pub fn history(&self, role: Role) -> &[[f64; 2]] {
        self.vehicle(role).history_slice()
    }

    /// The input applied in the last control period.
    pub fn last_input(&self, role: Role) -> ControlInput {
        self.vehicle(role).last_input
    }

    /// The driver's [`Driver::name`], `"external"` for an externally driven vehicle.
    pub fn driver_name(&self, role: Role) -> &str {
        self.vehicle(role).driver_name()
    }

    pub fn has_driver(&self, role: Role) -> bool {
        self.vehicle(role).driver.is_some()
    }

    /// Replaces a vehicle's driver (`None` = external), reset to the current episode's task and its episode
    /// started, as at a reset. A pairing [`new`](Self::new) refuses is refused here, changing nothing; so is
    /// a driver whose start fails.
    pub fn set_driver(&mut self, role: Role, mut driver: Option<Box<dyn Driver>>) -> Result<(), EnvError> {
        let other = self.vehicle(role.other()).driver.as_deref();
        let period = self.config.control_period_s;
        match role {
            Role::Ev => check_pairing(driver.as_deref(), other, period)?,
            Role::Tv => check_pairing(other, driver.as_deref(), period)?,
        }
        if let (Some(d), Some(s)) = (driver.as_mut(), self.scenario.as_ref()) {
            d.reset(if role == Role::Ev { &s.ev_task } else { &s.tv_task }, &self.config.road);
            d.start_episode()?;
        }
        self.tv_look_ahead = None;
        self.vehicle_mut(role).driver = driver;
        Ok(())
    }

    fn vehicle_mut(&mut self, role: Role) -> &mut Vehicle {
        match role {
            Role::Ev => &mut self.ev,
            Role::Tv => &mut self.tv,
        }
    }

    fn vehicle(&self, role: Role) -> &Vehicle {
        match role {
            Role::Ev => &self.ev,
            Role::Tv => &self.tv,
        }
    }

    pub fn scenario(&self) -> Option<&Scenario> {
        self.scenario.as_ref()
    }

    /// Time since reset, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn steps_taken(&self) -> usize {
        self.steps_taken
    }

    pub fn is_terminated(&self) -> bool {
        self.terminated
    }
}

/// Refuses drivers that cannot drive in a simulation of `control_period_s` or face each other: a driver
/// planning at another sampling time; a driver reading the other vehicle's true future (an oracle, which
/// finds it by simulating that vehicle's driver ahead) against a vehicle without a driver, or against
/// another such driver.
fn check_pairing(ev: Option<&dyn Driver>, tv: Option<&dyn Driver>, control_period_s: f64) -> Result<(), EnvError> {
    for (field, driver, other) in [("ev_driver", ev, tv), ("tv_driver", tv, ev)] {
        let Some(d) = driver else { continue };
        if let Some(t) = d.sampling_time_s().filter(|t| (t - control_period_s).abs() > 1e-9 * control_period_s) {
            return Err(EnvError::config(
                field,
                format!(
                    "`{}` plans {t} s steps, the simulation's control period is {control_period_s} s (build an MPC \
                     driver from SimConfig::mpc, which sets its dt)",
                    d.name()
                ),
            ));
        }
        if other.is_none() && d.other_future_steps() > 0 {
            return Err(EnvError::config(
                field,
                format!(
                    "`{}` needs the other vehicle's true future, which a vehicle without a driver (external, or an \
                     agent's) does not have",
                    d.name()
                ),
            ));
        }
    }
    if let (Some(ev), Some(tv)) = (ev, tv) {
        if ev.other_future_steps() > 0 && tv.other_future_steps() > 0 {
            return Err(EnvError::config(
                "tv_driver",
                format!(
                    "the EV's `{}` and the TV's `{}` both read the other vehicle's true future, which each finds by \
                     simulating the other ahead: two such drivers cannot face each other",
                    ev.name(),
                    tv.name()
                ),
            ));
        }
    }
    Ok(())
}

/// `decision`, refused if its input is not finite: a driver's bug (a NaN from a user's driver) is an error
/// naming it, not a vehicle that stops or leaves the road.
fn usable(decision: DriverDecision, driver: &dyn Driver) -> Result<DriverDecision, EnvError> {
    if decision.input.is_finite() {
        Ok(decision)
    } else {
        Err(EnvError::driver(driver.name(), format!("returned the non-finite input {:?}", decision.input)))
    }
}

/// `e`, a failure of the look-ahead made for `role`'s `driver`, saying so.
fn simulated_ahead_for(e: EnvError, role: Role, driver: &dyn Driver) -> EnvError {
    e.noting(&format!("simulated ahead for the {}'s {}", role.as_str(), driver.name()))
}

fn clip(u: ControlInput, mpc: &MpcConfig) -> ControlInput {
    let b = &mpc.bounds;
    ControlInput::new(u.accel.clamp(b.accel_min, b.accel_max), u.steer.clamp(-b.steer_max, b.steer_max))
}

/// One integration step of the plant (`h` seconds, holding the acceleration `accel` and the steering
/// whose [`BicycleModel::held_steering`] is `steering`, which a period's substeps share): the bicycle
/// model's RK4 step, except that brakes stop a vehicle rather than drive it backwards (the model's
/// `v' = a` would), and that the heading stays in `(-pi, pi]`. The deceleration is capped at what stops
/// the vehicle at the end of the step: the speed is linear in time under a held acceleration, so the
/// stages' speeds stay non-negative (to rounding), and a capped step ends at rest.
fn plant_step(model: &BicycleModel, state: &Vector4<f64>, accel: f64, steering: &HeldSteering, h: f64) -> Vector4<f64> {
    let stopping = -state[3].max(0.0) / h;
    let applied = accel.max(stopping);
    let mut next = model.rk4_step_held(state, applied, steering, h);
    next[3] = if applied > accel { 0.0 } else { next[3].max(0.0) };
    next[2] = wrapped_heading(next[2]);
    next
}

/// `psi` (rad) as the same direction in `(-pi, pi]`, unchanged (bit for bit) when it is in that range
/// already. A vehicle that turns a full circle (full steering does within seconds) points
/// the way it started: its observation, its reward's heading term and an MPC's heading cost, all of
/// which read the heading as a deviation from the road's direction, must see it so.
fn wrapped_heading(psi: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if psi > PI || psi <= -PI {
        let turned = psi - TAU * ((psi + PI) / TAU).floor();
        // Rounding may leave it a hair outside the range.
        if turned <= -PI {
            turned + TAU
        } else if turned > PI {
            turned - TAU
        } else {
            turned
        }
    } else {
        psi
    }
}
