"""Native vectorised ``LaneChangeMPC-v0``: all sub-environments step in Rust threads in one call.

``gymnasium.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)``.
Autoreset follows Gymnasium 1.x's next-step mode: the step after an episode ends resets that
sub-environment (its action is ignored, reward 0). ``reset(seed=s)`` gives sub-environment ``i`` the
first episode of a single environment reset with ``seed=s + i`` (a list gives one seed per
sub-environment); a reset without a seed, the episode that single environment's next ``reset()`` would
draw (from fresh entropy if it was never seeded), as Gymnasium's own vector forms reset theirs. Episodes
after an autoreset come from each sub-environment's own random stream in Rust.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from lanechange_mpc._config import env_count, observation_spec, seed_value
from lanechange_mpc._form import RustForm


class LaneChangeVectorEnv(RustForm, VectorEnv):
    """``num_envs`` copies of :class:`lanechange_mpc.env.LaneChangeEnv` (same keyword arguments).

    ``render()`` (``render_mode="rgb_array"``) returns the sub-environments' frames, a tuple of one per
    sub-environment, as Gymnasium's vector forms do (its vector ``RecordVideo`` and ``HumanRendering``
    tile them).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5, "autoreset_mode": AutoresetMode.NEXT_STEP}
    _EPISODE_ATTRIBUTES = {
        "_np_random": (np.random.Generator, type(None)),
        "_np_random_seed": (int, type(None)),
        "_last_rewards": (np.ndarray, type(None)),
        "_episode_generators": (np.ndarray,),
    }
    _FORM = "Gymnasium vector environment"

    def __init__(self, num_envs: int = 1, *, agent: str = "ev", render_mode: str | None = None, **options: Any) -> None:
        self.agent, self.num_envs = agent, env_count(num_envs)
        self._last_rewards: np.ndarray | None = None
        setup = self._build([agent], options, render_mode, num_envs=self.num_envs, autoreset="next_step")
        self.single_observation_space, self.observation_names = observation_spec(self._core)
        self.single_action_space = setup.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if options:
            raise ValueError("the vector env takes no reset options (the paper scenario is a single-env option)")
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds (one per sub-environment), got {len(seed)}")
            seeds = [seed_value(s, f"seed[{i}]") for i, s in enumerate(seed)]
        else:
            first = seed_value(seed)
            seeds = [None if first is None else first + i for i in range(self.num_envs)]
        super().reset(seed=seeds[0])
        obs = self._reset_batch(seeds)
        # The single environment's reset info in Gymnasium's vector layout (from the same builder as the
        # autoreset steps' reset infos).
        infos = self._open_core().reset_infos()
        return obs, infos

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        # The infos come from Rust in Gymnasium's vector layout, `_key` masks included, and a
        # sub-environment autoreset in this step has its reset info there, as in Gymnasium's vector forms.
        obs, rewards, terminated, truncated, infos = self._step_batch(actions)
        self._last_rewards = rewards
        return obs, rewards, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            return None
        return tuple(self._batch_frames(range(self.num_envs)))

    def close_extras(self, **kwargs: Any) -> None:
        self._core = None


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> LaneChangeVectorEnv:
    """Vector entry point registered with ``LaneChangeMPC-v0``."""
    return LaneChangeVectorEnv(num_envs=num_envs, **kwargs)
