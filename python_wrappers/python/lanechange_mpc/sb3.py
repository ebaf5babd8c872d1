"""A stable-baselines3 ``VecEnv`` over the native Rust batch (same-step autoreset, as SB3 expects)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from lanechange_mpc import _core
from lanechange_mpc._actions import action_array
from lanechange_mpc._config import EnvOptions

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn
except ImportError as e:  # pragma: no cover - depends on the installation
    raise ImportError('lanechange_mpc.sb3 needs stable-baselines3: pip install "lanechange-mpc[sb3]"') from e


class LaneChangeVecEnv(VecEnv):
    """``num_envs`` ``LaneChangeMPC-v0`` environments stepped in Rust threads.

    Done environments are reset in the same step; their last observation is in
    ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` tells a time limit from a
    termination.
    """

    def __init__(self, num_envs: int = 1, *, agent: str = "ev", timing_info: bool = False, **options: Any) -> None:
        config = EnvOptions(**options).to_json([agent])
        self._core = _core.BatchEnv(config, int(num_envs), "same_step", timing_info)
        low, high, _ = _core.AgentEnv(config).obs_spec()
        observation_space = spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)
        action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        super().__init__(int(num_envs), observation_space, action_space)
        self._actions: np.ndarray | None = None
        self._seed_rng = np.random.default_rng()

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else int(self._seed_rng.integers(0, 2**62))
        obs = self._core.reset(seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        # SB3 may pass (num_envs,) for one-dimensional action spaces and (num_envs, 2) here.
        shaped = np.reshape(actions, (self.num_envs, -1)) if np.size(actions) == 2 * self.num_envs else actions
        self._actions = np.ascontiguousarray(action_array(shaped, (self.num_envs, 2), "actions"))

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rewards, terminated, truncated, finals, infos = self._core.step(self._actions)
        self._actions = None
        stepped = infos.pop("_info")
        out_infos = []
        for i in range(self.num_envs):
            info = {key: values[i].item() for key, values in infos.items()} if stepped[i] else {}
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            if finals[i] is not None:
                info["terminal_observation"] = finals[i]
            out_infos.append(info)
        dones = np.logical_or(terminated, truncated)
        return obs, np.asarray(rewards, dtype=np.float32), dones, out_infos

    def close(self) -> None:
        self._core = None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None for _ in self._get_indices(indices)]
        raise AttributeError(f"LaneChangeVecEnv sub-environments have no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError("the Rust sub-environments have no settable attributes")

    def env_method(self, method_name: str, *args: Any, indices: VecEnvIndices = None, **kwargs: Any) -> list[Any]:
        raise AttributeError(f"the Rust sub-environments have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


def make_vec_env(n_envs: int = 1, **kwargs: Any) -> LaneChangeVecEnv:
    """``n_envs`` native environments as an SB3 ``VecEnv`` (keyword arguments as for ``gymnasium.make``)."""
    return LaneChangeVecEnv(num_envs=n_envs, **kwargs)
