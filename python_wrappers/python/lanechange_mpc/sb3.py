"""A stable-baselines3 ``VecEnv`` over the native Rust batch (same-step autoreset, as SB3 expects)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from lanechange_mpc._config import env_count, observation_spec, refuse_reset_options, seed_value
from lanechange_mpc._form import RustForm

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn
except ImportError as e:  # pragma: no cover - depends on the installation
    raise ImportError('lanechange_mpc.sb3 needs stable-baselines3: pip install "lanechange-mpc[sb3]"') from e


class LaneChangeVecEnv(RustForm, VecEnv):
    """``num_envs`` ``LaneChangeMPC-v0`` environments stepped in Rust threads.

    Done environments are reset in the same step; their last observation is in
    ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` tells a time limit from a
    termination. ``seed(s)`` then ``reset()`` gives environment ``i`` the first episode of a single
    ``LaneChangeMPC-v0`` reset with ``seed=s + i`` (SB3's convention). With ``render_mode="rgb_array"``,
    ``get_images()`` returns every environment's frame (so ``VecVideoRecorder`` works).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}
    _EPISODE_ATTRIBUTES = {
        "_seeds": (list,),
        "_options": (list, tuple),
        # Whatever step_async was given: step_wait checks it.
        "_actions": (object,),
        "reset_infos": (list,),
        "_last_rewards": (np.ndarray, type(None)),
        "_episode_generators": (np.ndarray,),
    }
    _FORM = "SB3 VecEnv"

    def __init__(self, num_envs: int = 1, *, agent: str = "ev", render_mode: str | None = None, **options: Any) -> None:
        # render_mode (set by _build) is read back by VecEnv.__init__ through get_attr.
        self.agent, self._last_rewards = agent, None
        num_envs = env_count(num_envs)
        setup = self._build([agent], options, render_mode, num_envs=num_envs, autoreset="same_step")
        observation_space, self.observation_names = observation_spec(self._core)
        super().__init__(num_envs, observation_space, setup.action_space)
        # VecEnv.__init__ keeps only the render modes; VecVideoRecorder reads the frame rate from here.
        self.metadata = {**type(self).metadata, **self.metadata}
        self._actions: np.ndarray | list[int] | None = None

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        # SB3's own adds each sub-environment's index to whatever it is given.
        return super().seed(seed_value(seed))

    def reset(self) -> np.ndarray:
        obs = self._reset_batch([seed_value(s, f"seed[{i}]") for i, s in enumerate(self._seeds)])
        self._reset_seeds()
        self._reset_options()
        # The single environment's reset info per environment, as DummyVecEnv keeps it.
        self.reset_infos = self._open_core().vehicle_states(list(range(self.num_envs)))
        return obs

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """SB3's reset options: none here (:func:`lanechange_mpc._config.refuse_reset_options`)."""
        refuse_reset_options(options, "SB3 VecEnv")
        super().set_options(options)

    def step_async(self, actions: np.ndarray) -> None:
        # SB3 passes (num_envs, 2); one environment's (2,) is unambiguous too. Any other shape goes on as
        # it is and is refused (a transposed batch would scramble the actions if it were reshaped).
        if self.action_kind != "meta" and self.num_envs == 1 and np.shape(actions) == (2,):
            actions = np.reshape(actions, (1, 2))
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        # The infos come from Rust as SB3's list of dicts (`TimeLimit.truncated`, `terminal_observation`).
        obs, rewards, terminated, truncated, infos = self._step_batch(self._actions)
        self._last_rewards = rewards
        self._actions = None
        # An environment reset in this step has its new episode's reset info, as in DummyVecEnv.
        reset = np.flatnonzero(terminated | truncated).tolist()
        if reset:
            for i, info in zip(reset, self._open_core().vehicle_states(reset)):
                self.reset_infos[i] = info
        return obs, rewards.astype(np.float32), terminated | truncated, infos

    def close(self) -> None:
        self._core = None

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return self._batch_frames(range(self.num_envs))

    #: Attributes every sub-environment shares, readable with ``get_attr``.
    SHARED_ATTRIBUTES = ("render_mode", "agent", "observation_names", "render_size", "action_kind", "render_hud")

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name not in self.SHARED_ATTRIBUTES:
            raise AttributeError(f"LaneChangeVecEnv sub-environments have no attribute {attr_name!r}; readable: {self.SHARED_ATTRIBUTES}")
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError("the Rust sub-environments have no settable attributes")

    def env_method(self, method_name: str, *args: Any, indices: VecEnvIndices = None, **kwargs: Any) -> list[Any]:
        """Only ``render`` (each selected environment's frame) is a sub-environment method here."""
        if method_name != "render":
            raise AttributeError(f"the Rust sub-environments have no method {method_name!r}; supported: 'render'")
        return self._batch_frames(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_vec_env(n_envs: int = 1, **kwargs: Any) -> LaneChangeVecEnv:
    """``n_envs`` native environments as an SB3 ``VecEnv`` (keyword arguments as for ``gymnasium.make``)."""
    return LaneChangeVecEnv(num_envs=n_envs, **kwargs)
