//! One simulation driven by one or two agents: normalised or meta-actions, observations, rewards, baselines, and snapshots that replay exactly.

use controller::{ControlInput, MpcConfig};
use predictor::{resample, GruPredictor};
use serde::{Deserialize, Serialize};

use super::config::AgentEnvConfig;
use super::meta::{ActionKind, MetaController};
use super::observation::ObservationLayout;
use crate::drivers::{Driver, DriverKind, DriverName, DriverRegistry, MpcStats};
use crate::error::EnvError;
use crate::scenario::Scenario;
use crate::simulation::{RngState, Role, Simulation, StepRecord};
use crate::trajectory::Trajectory;

/// What one step reports besides observations and rewards: the simulation's record of the step and each
/// agent's stage cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    pub record: StepRecord,
    /// Stage cost of each agent's vehicle (before scaling), in agent order.
    pub stage_costs: Vec<f64>,
}

/// One step's result, per agent in the config's agent order.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentStep {
    pub observations: Vec<Vec<f32>>,
    pub rewards: Vec<f64>,
    /// Collision or a vehicle off the road.
    pub terminated: bool,
    /// The episode reached `max_episode_steps` without terminating.
    pub truncated: bool,
    pub info: StepInfo,
}

/// A [`Simulation`] driven through normalised actions by one or two agents. A clone is a copy in the
/// same state that continues like the original, at the cost of the state's size (no replay); with the
/// condensed QP backend bit for bit (clarabel solvers are rebuilt on the copy's next call).
#[derive(Clone)]
pub struct AgentEnv {
    config: AgentEnvConfig,
    sim: Simulation,
    layout: ObservationLayout,
    predictor: Option<GruPredictor>,
    /// Where the config's and the baselines' driver names are built from.
    registry: DriverRegistry,
    /// Drivers consulted for baseline actions of an agent's vehicle, created on first use.
    baselines: Vec<(Role, DriverName, Box<dyn Driver>)>,
    /// The current episode, for evaluation metrics and rendering (bounded by the episode length; replaced
    /// at reset).
    trajectory: Option<Trajectory>,
    /// What changed the environment since the last reset, in order: replaying it on a fresh environment
    /// reproduces this one bit for bit (drivers, warm starts and baselines included).
    events: Vec<AgentEvent>,
    /// Per agent (config order), the MPC that executes its meta-actions (`action = meta` only).
    meta: Vec<MetaController>,
}

/// A state-changing call since the last reset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentEvent {
    /// `step` with these normalised actions.
    Step(Vec<[f64; 2]>),
    /// `step_meta` with these meta-action indices.
    Meta(Vec<usize>),
    /// `baseline_action` of this driver for this vehicle (its driver keeps state between calls).
    Baseline(Role, DriverName),
}

/// Everything needed to rebuild an [`AgentEnv`] exactly: its config, the current episode's scenario, the
/// random generator's position and the calls since the reset ([`AgentEnv::snapshot`]). Serialisable, so
/// environments can be pickled and copied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentEnvSnapshot {
    pub config: AgentEnvConfig,
    pub scenario: Option<Scenario>,
    pub rng: RngState,
    pub events: Vec<AgentEvent>,
}

impl AgentEnv {
    /// An environment whose drivers are all built in.
    pub fn new(config: AgentEnvConfig) -> Result<Self, EnvError> {
        Self::with_registry(config, DriverRegistry::new())
    }

    /// An environment whose config and baselines may also name the drivers of `registry`.
    pub fn with_registry(config: AgentEnvConfig, registry: DriverRegistry) -> Result<Self, EnvError> {
        config.validate()?;
        let s = &config.sim;
        // An agent's vehicle has no driver, but its name must still be one that exists.
        let driver = |field: &str, name: &DriverName, role: Role| -> Result<Option<Box<dyn Driver>>, EnvError> {
            if config.agents.contains(&role) {
                registry.check(field, name).map(|()| None)
            } else {
                registry.build(field, name, s, role)
            }
        };
        let ev = driver("ev_driver", &config.ev_driver, Role::Ev)?;
        let tv = driver("tv_driver", &config.tv_driver, Role::Tv)?;
        let sim = Simulation::new(s.clone(), ev, tv)?;
        let layout = ObservationLayout {
            config: config.observation,
            road_width_m: s.road.width(),
            max_speed_m_s: s.ev_mpc.bounds.v_max.max(s.tv_mpc.bounds.v_max) + 10.0,
        };
        let predictor = config.observation.prediction.then(GruPredictor::shipped);
        let meta = match config.action {
            ActionKind::Continuous => Vec::new(),
            ActionKind::Meta => {
                config.agents.iter().map(|&role| MetaController::new(&s.mpc(role))).collect::<Result<_, _>>()?
            }
        };
        Ok(Self {
            config,
            sim,
            layout,
            predictor,
            registry,
            baselines: Vec::new(),
            trajectory: None,
            events: Vec::new(),
            meta,
        })
    }

    /// Adds a driver that [`baseline_action`](Self::baseline_action) can then name.
    pub fn register_driver(&mut self, name: &str, factory: crate::drivers::DriverFactory) -> Result<(), EnvError> {
        self.registry.register(name, factory)
    }

    /// The state of this environment as a replayable record.
    pub fn snapshot(&self) -> AgentEnvSnapshot {
        AgentEnvSnapshot {
            config: self.config.clone(),
            scenario: self.sim.scenario().cloned(),
            rng: self.sim.rng_state(),
            events: self.events.clone(),
        }
    }

    /// An environment in exactly the state of `snapshot`'s: a fresh one, reset to the snapshot's scenario,
    /// with its calls replayed and its random generator repositioned. `registry` must hold the registered
    /// drivers the snapshot names (their names are checked; their behaviour is the caller's to keep).
    pub fn restore(snapshot: &AgentEnvSnapshot, registry: DriverRegistry) -> Result<Self, EnvError> {
        let mut env = Self::with_registry(snapshot.config.clone(), registry)?;
        if let Some(scenario) = &snapshot.scenario {
            env.reset(None, Some(scenario.clone()))?;
            for event in &snapshot.events {
                match event {
                    AgentEvent::Step(actions) => {
                        env.step(actions)?;
                    }
                    AgentEvent::Meta(actions) => {
                        env.step_meta(actions)?;
                    }
                    AgentEvent::Baseline(role, name) => {
                        env.baseline_action(*role, name)?;
                    }
                }
            }
        }
        env.sim.set_rng_state(&snapshot.rng);
        Ok(env)
    }

    pub fn config(&self) -> &AgentEnvConfig {
        &self.config
    }

    pub fn layout(&self) -> ObservationLayout {
        self.layout
    }

    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// Starts an episode: the given scenario, or a randomised one (re-seeded when `seed` is given).
    pub fn reset(&mut self, seed: Option<u64>, scenario: Option<Scenario>) -> Result<Vec<Vec<f32>>, EnvError> {
        let scenario = match scenario {
            Some(s) => self.sim.reset_to(s)?.clone(),
            None => self.sim.reset(seed)?.clone(),
        };
        let road = self.sim.config().road;
        for (role, _, driver) in &mut self.baselines {
            driver.reset(if *role == Role::Ev { &scenario.ev_task } else { &scenario.tv_task }, &road);
        }
        for (role, meta) in self.config.agents.iter().zip(&mut self.meta) {
            meta.reset(if *role == Role::Ev { &scenario.ev_task } else { &scenario.tv_task }, &road);
        }
        self.trajectory = Some(Trajectory::start(&self.sim)?);
        self.events.clear();
        Ok(self.observations())
    }

    /// Applies one normalised action per agent (`[-1, 1]^2`, mapped linearly onto
    /// `a in [accel_min, accel_max]`, `delta in [-steer_max, steer_max]`; values outside are clipped,
    /// non-finite values rejected without changing anything).
    pub fn step(&mut self, actions: &[[f64; 2]]) -> Result<AgentStep, EnvError> {
        let agents = &self.config.agents;
        if self.config.action != ActionKind::Continuous {
            return Err(EnvError::InvalidAction {
                vehicle: "agents".into(),
                reason: "this environment takes meta-actions (step_meta)".into(),
            });
        }
        self.check_not_truncated()?;
        if actions.len() != agents.len() {
            return Err(EnvError::InvalidAction {
                vehicle: "agents".into(),
                reason: format!("expected {} actions, got {}", agents.len(), actions.len()),
            });
        }
        let mut inputs = [None, None];
        for (role, a) in agents.iter().zip(actions) {
            if !(a[0].is_finite() && a[1].is_finite()) {
                return Err(EnvError::InvalidAction {
                    vehicle: role.as_str().into(),
                    reason: format!("action must be finite, got {a:?}"),
                });
            }
            inputs[*role as usize] = Some(self.denormalise(*role, *a));
        }
        let step = self.advance(inputs, [None, None])?;
        self.events.push(AgentEvent::Step(actions.to_vec()));
        Ok(step)
    }

    /// Applies one meta-action per agent ([`META_ACTIONS`](super::META_ACTIONS) indices): each agent's
    /// reference changes, then its vehicle's own GRU-MPC (safety constraint on) computes the input.
    pub fn step_meta(&mut self, actions: &[usize]) -> Result<AgentStep, EnvError> {
        if self.config.action != ActionKind::Meta {
            return Err(EnvError::InvalidAction {
                vehicle: "agents".into(),
                reason: "this environment takes continuous actions (step)".into(),
            });
        }
        self.check_not_truncated()?;
        let agents = self.config.agents.clone();
        if actions.len() != agents.len() {
            return Err(EnvError::InvalidAction {
                vehicle: "agents".into(),
                reason: format!("expected {} actions, got {}", agents.len(), actions.len()),
            });
        }
        if let Some((role, a)) = agents.iter().zip(actions).find(|(_, &a)| a >= super::META_ACTIONS.len()) {
            return Err(EnvError::InvalidAction {
                vehicle: role.as_str().into(),
                reason: format!("meta-action must be in 0..{}, got {a}", super::META_ACTIONS.len()),
            });
        }
        if self.sim.scenario().is_none() {
            return Err(EnvError::State("call reset before step".into()));
        }
        let (mut inputs, mut stats) = ([None, None], [None, None]);
        for ((role, &a), meta) in agents.iter().zip(actions).zip(&mut self.meta) {
            meta.apply(a)?;
            let decision = self.sim.consult(*role, meta.driver_mut())?;
            inputs[*role as usize] = Some(decision.input);
            stats[*role as usize] = decision.mpc;
        }
        let step = self.advance(inputs, stats)?;
        self.events.push(AgentEvent::Meta(actions.to_vec()));
        Ok(step)
    }

    fn check_not_truncated(&self) -> Result<(), EnvError> {
        if self.sim.scenario().is_some() && self.sim.steps_taken() >= self.config.max_episode_steps {
            return Err(EnvError::State(format!(
                "the episode was truncated after max_episode_steps = {} steps; call reset",
                self.config.max_episode_steps
            )));
        }
        Ok(())
    }

    /// The agents' current meta-action references `(lane, speed m/s)` (empty for continuous actions).
    pub fn meta_references(&self) -> Vec<(usize, f64)> {
        self.meta.iter().map(MetaController::reference).collect()
    }

    /// One simulation step with the agents' inputs, then rewards and observations. `agent_mpc` holds the
    /// solver statistics of the MPCs that computed agents' inputs (meta-actions), reported like drivers'.
    fn advance(
        &mut self,
        inputs: [Option<ControlInput>; 2],
        agent_mpc: [Option<MpcStats>; 2],
    ) -> Result<AgentStep, EnvError> {
        let agents = &self.config.agents;
        let mut record = self.sim.step(inputs[0], inputs[1])?;
        let truncated = !record.terminated && record.step >= self.config.max_episode_steps;
        record.ev_mpc = record.ev_mpc.or(agent_mpc[0]);
        record.tv_mpc = record.tv_mpc.or(agent_mpc[1]);
        let stage_costs: Vec<f64> = agents.iter().map(|&r| self.stage_cost(r, &record)).collect();
        let r = &self.config.reward;
        let penalty = if record.collision { r.collision_penalty } else { 0.0 }
            + if record.ev_off_road || record.tv_off_road { r.off_road_penalty } else { 0.0 };
        let rewards = stage_costs.iter().map(|c| -r.scale * c - penalty).collect();
        let terminated = record.terminated;
        if let Some(t) = self.trajectory.as_mut() {
            t.push(record.clone());
        }
        Ok(AgentStep {
            observations: self.observations(),
            rewards,
            terminated,
            truncated,
            info: StepInfo { record, stage_costs },
        })
    }

    /// The normalised action that driver `name` (built in or registered) would take for `role`'s vehicle
    /// now (baseline policies).
    pub fn baseline_action(&mut self, role: Role, name: &DriverName) -> Result<[f64; 2], EnvError> {
        if name.is(DriverKind::External) {
            return Err(EnvError::config("driver", "`external` has no actions of its own"));
        }
        let index = match self.baselines.iter().position(|(r, n, _)| *r == role && n == name) {
            Some(i) => i,
            None => {
                let s = self.sim.config();
                let mut driver = self.registry.build("driver", name, s, role)?.expect("only `external` has no driver");
                if let Some(scenario) = self.sim.scenario() {
                    driver.reset(if role == Role::Ev { &scenario.ev_task } else { &scenario.tv_task }, &s.road);
                }
                self.baselines.push((role, name.clone(), driver));
                self.baselines.len() - 1
            }
        };
        let driver = self.baselines[index].2.as_mut();
        let decision = self.sim.consult(role, driver)?;
        self.events.push(AgentEvent::Baseline(role, name.clone()));
        Ok(self.normalise(role, decision.input))
    }

    fn mpc(&self, role: Role) -> &MpcConfig {
        let s = self.sim.config();
        if role == Role::Ev {
            &s.ev_mpc
        } else {
            &s.tv_mpc
        }
    }

    fn denormalise(&self, role: Role, a: [f64; 2]) -> ControlInput {
        let b = &self.mpc(role).bounds;
        let (a0, a1) = (a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0));
        ControlInput::new(b.accel_min + 0.5 * (a0 + 1.0) * (b.accel_max - b.accel_min), a1 * b.steer_max)
    }

    fn normalise(&self, role: Role, u: ControlInput) -> [f64; 2] {
        let b = &self.mpc(role).bounds;
        [
            (2.0 * (u.accel - b.accel_min) / (b.accel_max - b.accel_min) - 1.0).clamp(-1.0, 1.0),
            (u.steer / b.steer_max).clamp(-1.0, 1.0),
        ]
    }

    /// Reference lane centre of `role`'s vehicle now, metres.
    fn reference_y(&self, role: Role) -> f64 {
        let scenario = self.sim.scenario().expect("reset before use");
        let task = if role == Role::Ev { &scenario.ev_task } else { &scenario.tv_task };
        self.sim.config().road.lane_center(task.reference_lane_at(self.sim.time_s()))
    }

    /// `||xi - xi_ref||_Q^2 + ||u||_R^2` of `role`'s vehicle after the step (x has no reference).
    fn stage_cost(&self, role: Role, record: &StepRecord) -> f64 {
        let (state, input) =
            if role == Role::Ev { (record.ev_state, record.ev_input) } else { (record.tv_state, record.tv_input) };
        let scenario = self.sim.scenario().expect("stepping implies a scenario");
        let v_ref = if role == Role::Ev { scenario.ev_task.reference_speed } else { scenario.tv_task.reference_speed };
        // x has no reference: its own value, so the x term vanishes.
        self.mpc(role).weights.stage_cost(&state, [state.x, self.reference_y(role), 0.0, v_ref], &input)
    }

    fn observations(&self) -> Vec<Vec<f32>> {
        self.config
            .agents
            .iter()
            .map(|&role| {
                let other = role.other();
                let history = self.sim.history(other);
                let prediction = self.predictor.as_ref().and_then(|p| {
                    let future = p.predict_batch(&[history], Some(&self.sim.config().road.lanes())).ok()?.remove(0);
                    let dt = self.sim.config().control_period_s;
                    Some(resample(
                        self.sim.state(other).position(),
                        &future,
                        p.config().dt_s,
                        ObservationLayout::PREDICTION_POINTS,
                        dt,
                    ))
                });
                self.layout.build(
                    &self.sim.state(role),
                    self.reference_y(role),
                    &self.sim.state(other),
                    history,
                    prediction.as_deref(),
                )
            })
            .collect()
    }

    /// The episode so far (start state included).
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.trajectory.as_ref()
    }

    /// The EV driver's latest prediction of the TV (for rendering), if it predicts.
    pub fn last_tv_prediction(&self) -> Option<&[[f64; 2]]> {
        self.trajectory.as_ref()?.tv_predictions.last().map(Vec::as_slice).filter(|p| !p.is_empty())
    }
}
