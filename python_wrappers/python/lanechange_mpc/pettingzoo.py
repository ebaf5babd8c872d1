"""A PettingZoo ``ParallelEnv`` in which two learned agents, ``"ev"`` and ``"tv"``, drive both vehicles."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from lanechange_mpc import _core
from lanechange_mpc._config import default_driver, hud_lines, observation_spec, reset_request, seed_value
from lanechange_mpc._form import RustForm

try:
    from pettingzoo import ParallelEnv
except ImportError as e:  # pragma: no cover - depends on the installation
    raise ImportError('lanechange_mpc.pettingzoo needs pettingzoo: pip install "lanechange-mpc[pettingzoo]"') from e


class LaneChangeParallelEnv(RustForm, ParallelEnv):
    """Both vehicles controlled by agents; observations, actions and rewards as in ``LaneChangeMPC-v0``
    (each ego-centric for its own vehicle, each rewarded with its own vehicle's stage cost)."""

    metadata = {"render_modes": ["rgb_array"], "name": "lanechange_mpc_v0", "render_fps": 5}

    _EPISODE_ATTRIBUTES = {"agents": (list,), "_np_random": (np.random.Generator, type(None)), "_last_rewards": (list,)}
    _FORM = "PettingZoo environment"

    def __init__(self, *, render_mode: str | None = None, **options: Any) -> None:
        self.possible_agents = ["ev", "tv"]
        self.agents: list[str] = []
        self._last_rewards: list[float | None] = [None, None]
        setup = self._build(self.possible_agents, options, render_mode)
        self.max_episode_steps = setup.options.max_episode_steps
        #: Names of the observation entries (the same for both agents, each ego-centric).
        self._observation_space, self.observation_names = observation_spec(self._core)
        self._action_space = setup.action_space
        self._np_random: np.random.Generator | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        # The same object on every call (PettingZoo's API test checks it).
        self._check_agent(agent)
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        self._check_agent(agent)
        return self._action_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise _core.ConfigError(f"invalid agent {agent!r}; expected one of {self.possible_agents}")

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        # Seeded like the single environment: the same seed gives the same scenario.
        request = reset_request(options, strict=False)
        seed = seed_value(seed)
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        try:
            obs = self._open_core().reset(request.episode_seed(self._np_random), request.scenario)
        except _core.DriverError:
            self.agents = []  # a driver failed to start the episode: none is under way
            raise
        self.agents = list(self.possible_agents)
        # The single environment's reset info (both states, time, step, drivers), for each agent.
        # Each agent's its own dict (a wrapper editing one leaves the other's alone).
        return dict(zip(self.agents, obs)), {a: self._open_core().vehicle_states() for a in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise _core.EpisodeStateError("call reset() before step() (no episode has started, the last one has ended, or its reset failed)")
        if not isinstance(actions, dict):
            raise _core.InvalidActionError(f"actions must be a dict {{agent: action}} for the agents {self.agents}, got {type(actions).__name__}")
        missing = set(self.agents) - set(actions)
        if missing:
            raise _core.InvalidActionError(f"missing actions for {sorted(missing)}")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise _core.InvalidActionError(f"actions for agents that are not playing: {sorted(map(str, unknown))}; the agents are {self.agents}")
        ordered = [actions[agent] for agent in self.possible_agents]
        obs, rewards, terminated, truncated, infos = self._step_agents(ordered, [f"action of {agent!r}" for agent in self.possible_agents])
        self._last_rewards = list(rewards)
        agents = list(self.agents)
        if terminated or truncated:
            self.agents = []
        return (
            dict(zip(agents, obs)),
            {a: float(r) for a, r in zip(agents, rewards)},
            {a: bool(terminated) for a in agents},
            {a: bool(truncated) for a in agents},
            dict(zip(agents, infos)),
        )

    def episode_metrics(self) -> dict[str, Any]:
        """Evaluation metrics of the current episode, computed as by the baseline evaluation (the EV's, as
        in an evaluation; the cut-in columns are the TV's)."""
        import json

        return json.loads(self._open_core().episode_metrics())

    def baseline_action(self, agent: str, driver: str | None = None) -> np.ndarray:
        """The normalised action ``driver`` (built in, or an added :class:`lanechange_mpc.MpcDriver`'s name;
        default the one ``agent``'s vehicle has without an agent: ``gru_mpc`` for the EV, ``mpc`` for the
        TV) would take for ``agent``'s vehicle now: an MPC baseline for either player, in float64 (as for
        the single environment's ``baseline_action``). A meta-action environment (``action="meta"``) has
        none: its actions are references for each vehicle's own GRU-MPC (``keep``, 0, drives it on its
        current reference)."""
        self._check_agent(agent)
        self._check_continuous_actions()
        driver = default_driver(agent) if driver is None else driver
        return np.asarray(self._open_core().baseline_action(agent, driver), dtype=np.float64)

    def add_driver(self, driver: Any) -> str:
        """Registers an :class:`lanechange_mpc.MpcDriver` for :meth:`baseline_action`; returns its name."""
        self._register_driver(driver)
        return driver.name

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        core = self._open_core()
        hud = hud_lines(core.vehicle_states(), self.possible_agents, self._last_rewards) if self.render_hud else []
        return core.render_rgb(*self.render_size, hud)

    def close(self) -> None:
        """Frees the Rust core: afterwards ``reset`` and ``step`` raise ``EpisodeStateError`` (and no agent
        is playing)."""
        self._core = None
        self.agents = []

    def set_state(self, state: dict[str, Any]) -> None:
        """As for every form (:meth:`lanechange_mpc._form.RustForm.set_state`); the snapshot's ``agents``
        must be both or none (between episodes), as only this form's steps leave them."""
        if isinstance(state, dict) and state.get("agents", []) not in ([], self.possible_agents):
            raise _core.ConfigError(f"invalid environment state: its `agents` must be [] or {self.possible_agents}, got {state['agents']!r}")
        super().set_state(state)


def parallel_env(**kwargs: Any) -> LaneChangeParallelEnv:
    """The two-agent environment (keyword arguments as for ``gymnasium.make``, except ``agent``)."""
    return LaneChangeParallelEnv(**kwargs)
