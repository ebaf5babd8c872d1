"""Native vectorised ``LaneChangeMPC-v0``: all sub-environments step in Rust threads in one call.

``gymnasium.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)``.
Autoreset follows Gymnasium 1.x's next-step mode: the step after an episode ends resets that
sub-environment (its action is ignored, reward 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from lanechange_mpc import _core
from lanechange_mpc._actions import action_array
from lanechange_mpc._config import EnvOptions

class LaneChangeVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`lanechange_mpc.env.LaneChangeEnv` (same keyword arguments)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, agent: str = "ev", timing_info: bool = False, **options: Any) -> None:
        options.pop("render_mode", None)
        self.num_envs = int(num_envs)
        config = EnvOptions(**options).to_json([agent])
        self._core = _core.BatchEnv(config, self.num_envs, "next_step", timing_info)
        low, high, _ = _core.AgentEnv(config).obs_spec()
        self.single_observation_space = spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if options:
            raise ValueError("the vector env takes no reset options (the paper scenario is a single-env option)")
        if isinstance(seed, list):
            seed = seed[0] if seed else None
        super().reset(seed=seed)
        base = int(self.np_random.integers(0, 2**62))
        return self._core.reset(base), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = action_array(actions, (self.num_envs, 2), "actions")
        obs, rewards, terminated, truncated, _, infos = self._core.step(np.ascontiguousarray(a))
        return obs, np.asarray(rewards, dtype=np.float64), np.asarray(terminated), np.asarray(truncated), _vector_infos(infos)

    def close_extras(self, **kwargs: Any) -> None:
        self._core = None


def _vector_infos(infos: dict[str, np.ndarray]) -> dict[str, Any]:
    """Gymnasium's vector ``info`` layout: an array per key plus a boolean ``_key`` mask (False where the
    sub-environment was reset instead of stepped)."""
    mask = infos.pop("_info")
    out: dict[str, Any] = {}
    for key, values in infos.items():
        out[key] = values
        out["_" + key] = mask
    return out


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> LaneChangeVectorEnv:
    """Vector entry point registered with ``LaneChangeMPC-v0``."""
    return LaneChangeVectorEnv(num_envs=num_envs, **kwargs)

