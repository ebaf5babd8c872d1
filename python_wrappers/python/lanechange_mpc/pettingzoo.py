"""A PettingZoo ``ParallelEnv`` in which two learned agents, ``"ev"`` and ``"tv"``, drive both vehicles."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from lanechange_mpc import _core
from lanechange_mpc._actions import action_array, meta_indices
from lanechange_mpc._config import episode_from_reset, form_setup, observation_spec
from lanechange_mpc._state import RustStateMixin

try:
    from pettingzoo import ParallelEnv
except ImportError as e:  # pragma: no cover - depends on the installation
    raise ImportError('lanechange_mpc.pettingzoo needs pettingzoo: pip install "lanechange-mpc[pettingzoo]"') from e


class LaneChangeParallelEnv(RustStateMixin, ParallelEnv):
    """Both vehicles controlled by agents; observations, actions and rewards as in ``LaneChangeMPC-v0``
    (each ego-centric for its own vehicle, each rewarded with its own vehicle's stage cost)."""

    metadata = {"render_modes": ["rgb_array"], "name": "lanechange_mpc_v0", "render_fps": 5}

    _CORE_TYPE = _core.AgentEnv
    _EPISODE_ATTRIBUTES = ("agents", "_steps", "_np_random")

    def __init__(self, *, render_mode: str | None = None, **options: Any) -> None:
        self.possible_agents = ["ev", "tv"]
        self.agents: list[str] = []
        self.render_mode = render_mode
        setup = form_setup(self.possible_agents, options)
        self.max_episode_steps = setup.options.max_episode_steps
        self._timing_info = False
        self._core = _core.AgentEnv(setup.config_json)
        self._observation_space, _ = observation_spec(self._core)
        self.action_kind, self.action_names = setup.options.action, setup.action_names
        self._action_space = setup.action_space
        self._steps = 0
        self._np_random: np.random.Generator | None = None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        # Seeded like the single environment: the same seed gives the same scenario.
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        episode_seed, scenario = episode_from_reset(self._np_random, options, strict=False)
        obs = self._core.reset(episode_seed, scenario)
        self.agents = list(self.possible_agents)
        self._steps = 0
        return dict(zip(self.agents, obs)), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise _core.EpisodeStateError("call reset() before step() (the episode has ended)")
        missing = set(self.agents) - set(actions)
        if missing:
            raise _core.InvalidActionError(f"missing actions for {sorted(missing)}")
        if self.action_kind == "meta":
            indices = [meta_indices(actions[agent], 1, f"action of {agent!r}")[0] for agent in self.possible_agents]
            obs, rewards, terminated, info = self._core.step_meta(indices)
        else:
            pairs = []
            for agent in self.possible_agents:
                a = action_array(actions[agent], (2,), f"action of {agent!r}")
                pairs.append((float(a[0]), float(a[1])))
            obs, rewards, terminated, info = self._core.step(pairs)
        self._steps += 1
        truncated = not terminated and self._steps >= self.max_episode_steps
        agents = list(self.agents)
        if terminated or truncated:
            self.agents = []
        return (
            dict(zip(agents, obs)),
            {a: float(r) for a, r in zip(agents, rewards)},
            {a: bool(terminated) for a in agents},
            {a: bool(truncated) for a in agents},
            {a: dict(info) for a in agents},
        )

    def render(self) -> np.ndarray | None:
        return self._core.render_rgb() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        pass


def parallel_env(**kwargs: Any) -> LaneChangeParallelEnv:
    """The two-agent environment (keyword arguments as for ``gymnasium.make``, except ``agent``)."""
    return LaneChangeParallelEnv(**kwargs)
