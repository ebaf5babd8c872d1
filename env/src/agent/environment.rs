//! One simulation driven by one or two agents: normalised or meta-actions, observations, rewards, baselines,
//! and snapshots of the full state.

use controller::{ControlInput, MpcConfig};
use predictor::{resample, GruPredictor};
use serde::{Deserialize, Serialize};

use super::config::AgentEnvConfig;
use super::meta::{ActionKind, MetaController};
use super::observation::ObservationLayout;
use super::snapshot_bytes::{decode, encode, other_version, SnapshotKind};
use crate::drivers::{Driver, DriverKind, DriverName, DriverRegistry, DriverState, MpcStats};
use crate::error::EnvError;
use crate::scenario::Scenario;
use crate::simulation::{Role, Simulation, SimulationSnapshot, StepRecord};
use crate::trajectory::Trajectory;

/// What one step reports besides observations and rewards: the simulation's record of the step and each
/// agent's stage cost.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    pub record: StepRecord,
    /// Stage cost of each agent's vehicle (before scaling), in agent order.
    pub stage_costs: Vec<f64>,
}

/// A single-agent step's reward and outcome flags (its observation and info went into the caller's
/// buffers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OneStep {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

/// Per vehicle (EV, TV), the inputs meta-actions chose and the statistics of the MPCs that computed them.
type MetaInputs = ([Option<ControlInput>; 2], [Option<MpcStats>; 2]);

/// A step's rewards (in agent order; unused entries 0) and outcome flags.
struct Outcome {
    rewards: [f64; 2],
    terminated: bool,
    truncated: bool,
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
    /// Per agent (config order), the MPC that executes its meta-actions (`action = meta` only).
    meta: Vec<MetaController>,
    /// Per vehicle, the answers of [`baseline_action`](Self::baseline_action) since the last step, one per
    /// driver asked, and the inputs they normalise: the next step applies that input for an action equal
    /// to one of them bit for bit, so that stepping with a baseline's action drives exactly as the baseline
    /// (normalising and back rounds).
    baseline_inputs: [Vec<BaselineInput>; 2],
}

/// A baseline's normalised action and the input it came from (see `AgentEnv::baseline_inputs`), and the
/// driver that answered: asked again before the next step, it gives the same answer without another solve
/// (a solve warm-starts the next, which would move the answer in its last digits), whatever other drivers
/// were asked in between.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineInput {
    pub action: [f64; 2],
    pub input: ControlInput,
    pub driver: DriverName,
}

/// The version of [`AgentEnvSnapshot`]'s layout; [`AgentEnv::restore`] refuses others.
pub const SNAPSHOT_VERSION: u32 = 8;

/// A baseline driver's part of an [`AgentEnvSnapshot`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineSnapshot {
    pub role: Role,
    pub name: DriverName,
    pub state: DriverState,
}

/// Everything needed to rebuild an [`AgentEnv`] exactly, at the cost of the state's size (nothing is
/// replayed): its config, the simulation's full state (vehicles, histories, drivers' plans and warm
/// starts, clock, step count, random generator), the episode's record, the meta-action controllers' and
/// the baseline drivers' states ([`AgentEnv::snapshot`]). Serialisable, so environments can be pickled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentEnvSnapshot {
    pub version: u32,
    #[serde(with = "super::snapshot_bytes::config_as_text_in_binary")]
    pub config: AgentEnvConfig,
    pub sim: SimulationSnapshot,
    pub trajectory: Option<Trajectory>,
    /// Per agent with `action = meta`: its reference `(lane, speed m/s)` and its MPC driver's state.
    pub meta: Vec<(usize, f64, DriverState)>,
    pub baselines: Vec<BaselineSnapshot>,
    /// Per vehicle, the baseline actions the next step maps back exactly (see [`BaselineInput`]).
    pub baseline_inputs: [Vec<BaselineInput>; 2],
}

impl AgentEnvSnapshot {
    /// The compact binary form (see `snapshot_bytes`): what pickling uses.
    pub fn to_bytes(&self) -> Result<Vec<u8>, EnvError> {
        encode(SnapshotKind::AgentEnv, self)
    }

    /// A snapshot from [`to_bytes`](Self::to_bytes)'s output; foreign, truncated or tampered bytes are an
    /// error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, EnvError> {
        decode(SnapshotKind::AgentEnv, bytes)
    }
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
                return registry.check(field, name).map(|()| None);
            }
            registry.build(field, name, s, role)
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
            meta,
            baseline_inputs: [Vec::new(), Vec::new()],
        })
    }

    /// Adds a driver that [`baseline_action`](Self::baseline_action) can then name.
    pub fn register_driver(&mut self, name: &str, factory: crate::drivers::DriverFactory) -> Result<(), EnvError> {
        self.registry.register(name, factory)
    }

    /// The full state of this environment (see [`AgentEnvSnapshot`]).
    pub fn snapshot(&self) -> AgentEnvSnapshot {
        AgentEnvSnapshot {
            version: SNAPSHOT_VERSION,
            config: self.config.clone(),
            sim: self.sim.snapshot(),
            trajectory: self.trajectory.clone(),
            meta: self.meta.iter().map(MetaController::snapshot).collect(),
            baselines: self
                .baselines
                .iter()
                .map(|(role, name, driver)| BaselineSnapshot { role: *role, name: name.clone(), state: driver.state() })
                .collect(),
            baseline_inputs: self.baseline_inputs.clone(),
        }
    }

    /// An environment in exactly the state of `snapshot`'s: built from its config, then every part put
    /// back (no call is replayed). `registry` must hold the registered drivers the snapshot names (their
    /// Rust state is restored; a Python predictor's own state is the caller's to copy). A snapshot of
    /// another version, or one whose parts do not fit its config, is an error naming the field.
    pub fn restore(snapshot: &AgentEnvSnapshot, registry: DriverRegistry) -> Result<Self, EnvError> {
        if snapshot.version != SNAPSHOT_VERSION {
            return Err(other_version(snapshot.version));
        }
        let mut env = if registry.is_empty() {
            Self::built_in(&snapshot.config)?
        } else {
            Self::with_registry(snapshot.config.clone(), registry)?
        };
        env.sim.restore(&snapshot.sim)?;
        if snapshot.meta.len() != env.meta.len() {
            return Err(EnvError::config(
                "state.meta",
                format!("{} meta-action controllers for {} agents", snapshot.meta.len(), env.meta.len()),
            ));
        }
        let scenario = env.sim.scenario().cloned();
        let road = env.sim.config().road;
        let task = |role: Role| scenario.as_ref().map(|s| if role == Role::Ev { s.ev_task } else { s.tv_task });
        for ((role, meta), state) in env.config.agents.iter().zip(&mut env.meta).zip(&snapshot.meta) {
            if let Some(task) = task(*role) {
                meta.reset(&task, &road);
            }
            meta.restore(state, &road)?;
        }
        for baseline in &snapshot.baselines {
            let mut driver = env
                .registry
                .build("state.baselines", &baseline.name, env.sim.config(), baseline.role)?
                .ok_or_else(|| EnvError::config("state.baselines", "`external` has no actions of its own"))?;
            if let Some(task) = task(baseline.role) {
                driver.reset(&task, &road);
            }
            driver.set_state(&baseline.state)?;
            env.baselines.push((baseline.role, baseline.name.clone(), driver));
        }
        // The record is what the episode's metrics are computed from: an episode under way has one, and it
        // tells how the episode ended.
        match (&snapshot.trajectory, env.sim.scenario().is_some()) {
            (Some(t), true) => {
                if t.ev_states.len() != env.sim.steps_taken() + 1 {
                    return Err(EnvError::config(
                        "state.trajectory",
                        format!("{} states for {} steps taken", t.ev_states.len(), env.sim.steps_taken()),
                    ));
                }
                if env.sim.is_terminated() && !(t.collision || t.off_road) {
                    return Err(EnvError::config(
                        "state.sim.terminated",
                        "the episode's record has neither a collision nor an off-road step to have ended it",
                    ));
                }
            }
            (None, false) => {}
            (None, true) => return Err(EnvError::config("state.trajectory", "an episode under way needs its record")),
            (Some(_), false) => {
                return Err(EnvError::config("state.trajectory", "a record, but no episode under way (no scenario)"))
            }
        }
        env.trajectory = snapshot.trajectory.clone();
        env.baseline_inputs = snapshot.baseline_inputs.clone();
        Ok(env)
    }

    /// A new environment of `config` whose drivers are all built in, copied from one built earlier when
    /// this process restored a snapshot of the same config recently: a copy costs the state's size, a
    /// construction validates the config and builds every controller.
    fn built_in(config: &AgentEnvConfig) -> Result<Self, EnvError> {
        /// Configs remembered (the most recently used first): enough for a few kinds of environment
        /// restored in turn, a bounded memory.
        const REMEMBERED: usize = 4;
        static BUILT: std::sync::Mutex<Vec<AgentEnv>> = std::sync::Mutex::new(Vec::new());
        // A poisoned lock only means another thread panicked while holding it: the list is still valid.
        let mut built = BUILT.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(i) = built.iter().position(|env| env.config == *config) {
            built[..=i].rotate_right(1);
            return Ok(built[0].clone());
        }
        drop(built);
        let env = Self::new(config.clone())?;
        let mut built = BUILT.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        // Threads restoring a batch may have built the same config at once: remember it once.
        if !built.iter().any(|known| known.config == *config) {
            built.insert(0, env.clone());
            built.truncate(REMEMBERED);
        }
        Ok(env)
    }

    pub fn config(&self) -> &AgentEnvConfig {
        &self.config
    }

    pub fn layout(&self) -> ObservationLayout {
        self.layout
    }

    /// See [`Simulation::use_random_stream`].
    pub(crate) fn use_random_stream(&mut self, stream: u64) {
        self.sim.use_random_stream(stream);
    }

    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// The vehicle no agent drives (`None` with two agents): its driver acts at every step.
    pub fn driven_role(&self) -> Option<Role> {
        match self.config.agents.as_slice() {
            [agent] => Some(agent.other()),
            _ => None,
        }
    }

    /// [`Simulation::supply_prediction`] for the driven vehicle's driver: its next step uses `positions`
    /// instead of calling its predictor.
    pub fn supply_prediction(&mut self, positions: Vec<[f64; 2]>) -> Result<(), EnvError> {
        let role = self.driven_role().ok_or_else(|| EnvError::State("both vehicles are driven by agents".into()))?;
        self.sim.supply_prediction(role, positions)
    }

    /// Starts an episode: the given scenario, or a randomised one (re-seeded when `seed` is given). A
    /// scenario the simulation refuses changes nothing (an episode under way goes on). If anything else
    /// fails (a driver's start), no episode is under way: stepping waits for the next reset, and a
    /// snapshot holds no part of the episode before.
    pub fn reset(&mut self, seed: Option<u64>, scenario: Option<Scenario>) -> Result<Vec<Vec<f32>>, EnvError> {
        let placed = match scenario {
            Some(s) => self.sim.reset_to(s).cloned(),
            None => self.sim.reset(seed).cloned(),
        };
        let started = match placed {
            Ok(scenario) => self.start_episode(&scenario),
            // A scenario the simulation refused changed nothing: the episode under way goes on.
            Err(e) if self.sim.scenario().is_some() => return Err(e),
            Err(e) => Err(e),
        };
        if started.is_err() {
            // Anything else failed (a driver's start, or a refused scenario with no episode under way):
            // none is under way.
            self.sim.abandon_episode();
            self.trajectory = None;
            self.baseline_inputs.iter_mut().for_each(Vec::clear);
        }
        started
    }

    /// After the simulation's reset to `scenario`: the baselines, meta-action controllers and the episode's
    /// record start, and each baseline's predictor once ([`Self::shares_a_started_predictor`]).
    fn start_episode(&mut self, scenario: &Scenario) -> Result<Vec<Vec<f32>>, EnvError> {
        let road = self.sim.config().road;
        for (role, _, driver) in &mut self.baselines {
            driver.reset(if *role == Role::Ev { &scenario.ev_task } else { &scenario.tv_task }, &road);
        }
        for (role, meta) in self.config.agents.iter().zip(&mut self.meta) {
            meta.reset(if *role == Role::Ev { &scenario.ev_task } else { &scenario.tv_task }, &road);
        }
        self.baseline_inputs.iter_mut().for_each(Vec::clear);
        self.trajectory = Some(Trajectory::restart(self.trajectory.take(), &self.sim)?);
        let starting: Vec<usize> = (0..self.baselines.len()).filter(|&i| !self.shares_a_started_predictor(i)).collect();
        for i in starting {
            self.baselines[i].2.start_episode()?;
        }
        Ok(self.observations())
    }

    /// Whether baseline `index` shares its predictor object with a driver started before it in this
    /// episode: a simulation driver or an earlier baseline of the same name (built from the same registered
    /// driver, so on the same object), which must not be started again mid-use.
    fn shares_a_started_predictor(&self, index: usize) -> bool {
        let name = &self.baselines[index].1;
        [Role::Ev, Role::Tv].into_iter().any(|role| self.sim.driver_name(role) == name.as_str())
            || self.baselines[..index].iter().any(|(_, earlier, _)| earlier == name)
    }

    /// Applies one normalised action per agent (`[-1, 1]^2`, mapped linearly onto
    /// `a in [accel_min, accel_max]`, `delta in [-steer_max, steer_max]`; values outside are clipped,
    /// non-finite values rejected without changing anything).
    pub fn step(&mut self, actions: &[[f64; 2]]) -> Result<AgentStep, EnvError> {
        let inputs = self.continuous_inputs(actions)?;
        self.advance(inputs, [None, None])
    }

    /// [`step`](Self::step) of a single-agent environment, its observation written into `obs` and its
    /// info into `info` (the batch path: nothing is allocated once the episode's buffers exist).
    pub(crate) fn step_one_into(
        &mut self,
        action: &[f64; 2],
        obs: &mut [f32],
        info: &mut StepInfo,
    ) -> Result<OneStep, EnvError> {
        let inputs = self.continuous_inputs(std::slice::from_ref(action))?;
        self.advance_one_into(inputs, [None, None], obs, info)
    }

    /// [`step_meta`](Self::step_meta) of a single-agent environment into `obs` and `info` (as
    /// [`step_one_into`](Self::step_one_into)).
    pub(crate) fn step_meta_one_into(
        &mut self,
        action: usize,
        obs: &mut [f32],
        info: &mut StepInfo,
    ) -> Result<OneStep, EnvError> {
        let (inputs, stats) = self.meta_inputs(&[action])?;
        self.advance_one_into(inputs, stats, obs, info)
    }

    /// The agents' inputs for normalised actions, checked.
    fn continuous_inputs(&self, actions: &[[f64; 2]]) -> Result<[Option<ControlInput>; 2], EnvError> {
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
            let answered =
                self.baseline_inputs[*role as usize].iter().find(|b| b.action.map(f64::to_bits) == a.map(f64::to_bits));
            inputs[*role as usize] = Some(match answered {
                Some(b) => b.input,
                None => self.denormalise(*role, *a),
            });
        }
        Ok(inputs)
    }

    /// Applies one meta-action per agent ([`META_ACTIONS`](super::META_ACTIONS) indices): each agent's
    /// reference changes, then its vehicle's own GRU-MPC (safety constraint on) computes the input.
    pub fn step_meta(&mut self, actions: &[usize]) -> Result<AgentStep, EnvError> {
        let (inputs, stats) = self.meta_inputs(actions)?;
        self.advance(inputs, stats)
    }

    /// The agents' inputs for meta-actions (each agent's MPC consulted), checked, and those MPCs' statistics.
    fn meta_inputs(&mut self, actions: &[usize]) -> Result<MetaInputs, EnvError> {
        if self.config.action != ActionKind::Meta {
            return Err(EnvError::InvalidAction {
                vehicle: "agents".into(),
                reason: "this environment takes continuous actions (step)".into(),
            });
        }
        self.check_not_truncated()?;
        let agents = &self.config.agents;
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
        for ((role, &a), meta) in self.config.agents.iter().zip(actions).zip(&mut self.meta) {
            meta.apply(a)?;
            let decision = self.sim.consult(*role, meta.driver_mut())?;
            inputs[*role as usize] = Some(decision.input);
            stats[*role as usize] = decision.mpc;
        }
        Ok((inputs, stats))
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
        let mut info = StepInfo::default();
        let outcome = self.advance_into(inputs, agent_mpc, &mut info)?;
        Ok(AgentStep {
            observations: self.observations(),
            rewards: outcome.rewards[..self.config.agents.len()].to_vec(),
            terminated: outcome.terminated,
            truncated: outcome.truncated,
            info,
        })
    }

    /// [`advance`](Self::advance) of a single-agent environment into `obs` and `info`.
    fn advance_one_into(
        &mut self,
        inputs: [Option<ControlInput>; 2],
        agent_mpc: [Option<MpcStats>; 2],
        obs: &mut [f32],
        info: &mut StepInfo,
    ) -> Result<OneStep, EnvError> {
        let outcome = self.advance_into(inputs, agent_mpc, info)?;
        self.write_observation(self.config.agents[0], obs);
        Ok(OneStep { reward: outcome.rewards[0], terminated: outcome.terminated, truncated: outcome.truncated })
    }

    /// The simulation step and its rewards (per agent, in agent order; unused entries 0), its info
    /// written into `info` (whose buffers are reused).
    fn advance_into(
        &mut self,
        inputs: [Option<ControlInput>; 2],
        agent_mpc: [Option<MpcStats>; 2],
        info: &mut StepInfo,
    ) -> Result<Outcome, EnvError> {
        let mut record = self.sim.step(inputs[0], inputs[1])?;
        self.baseline_inputs.iter_mut().for_each(Vec::clear);
        let truncated = !record.terminated && record.step >= self.config.max_episode_steps;
        record.ev_mpc = record.ev_mpc.or(agent_mpc[0]);
        record.tv_mpc = record.tv_mpc.or(agent_mpc[1]);
        info.stage_costs.clear();
        for &role in &self.config.agents {
            info.stage_costs.push(self.stage_cost(role, &record));
        }
        let r = &self.config.reward;
        let penalty = if record.collision { r.collision_penalty } else { 0.0 }
            + if record.ev_off_road || record.tv_off_road { r.off_road_penalty } else { 0.0 };
        let mut rewards = [0.0; 2];
        for (reward, c) in rewards.iter_mut().zip(&info.stage_costs) {
            *reward = -r.scale * c - penalty;
        }
        let terminated = record.terminated;
        if let Some(t) = self.trajectory.as_mut() {
            t.push(record.clone());
        }
        info.record = record;
        Ok(Outcome { rewards, terminated, truncated })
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
                let index = self.baselines.len() - 1;
                if self.sim.scenario().is_some() && !self.shares_a_started_predictor(index) {
                    // Built mid-episode on an object no driver uses yet: its episode starts now.
                    if let Err(e) = self.baselines[index].2.start_episode() {
                        self.baselines.pop();
                        return Err(e);
                    }
                }
                index
            }
        };
        if let Some(answered) = self.baseline_inputs[role as usize].iter().find(|b| &b.driver == name) {
            return Ok(answered.action);
        }
        let driver = self.baselines[index].2.as_mut();
        let input = self.sim.consult(role, driver)?.input;
        let action = self.normalise(role, input);
        self.baseline_inputs[role as usize].push(BaselineInput { action, input, driver: name.clone() });
        Ok(action)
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
                let mut obs = vec![0.0; self.layout.len()];
                self.write_observation(role, &mut obs);
                obs
            })
            .collect()
    }

    /// `role`'s observation into `obs` ([`ObservationLayout::len`] values); allocates only for an
    /// observed GRU prediction.
    fn write_observation(&self, role: Role, obs: &mut [f32]) {
        let other = role.other();
        let history = self.sim.history(other);
        let prediction = self.predictor.as_ref().and_then(|p| {
            let future = p.predict_batch(&[history], Some(&self.sim.config().road)).ok()?.remove(0);
            let dt = self.sim.config().control_period_s;
            Some(resample(
                self.sim.state(other).position(),
                &future,
                p.config().dt_s,
                ObservationLayout::PREDICTION_POINTS,
                dt,
            ))
        });
        self.layout.write(
            &self.sim.state(role),
            self.reference_y(role),
            &self.sim.state(other),
            history,
            prediction.as_deref(),
            obs,
        );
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
