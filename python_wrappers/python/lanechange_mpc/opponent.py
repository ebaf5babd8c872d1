"""A learner against a learned opponent: a stable-baselines3 ``VecEnv`` of two-vehicle environments in
which the learner drives one vehicle and a fixed policy the other (the building block of
:mod:`lanechange_mpc.self_play`, and of any training against a frozen checkpoint)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from lanechange_mpc._config import env_count, refuse_reset_options, seed_value
from lanechange_mpc._core import ConfigError
from lanechange_mpc.policy_memory import PolicyMemory

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn
except ImportError as e:  # pragma: no cover - depends on the installation
    raise ImportError('lanechange_mpc.opponent needs stable-baselines3: pip install "lanechange-mpc[sb3]"') from e

#: The other vehicle's agent of each learner.
OTHER_AGENT = {"ev": "tv", "tv": "ev"}


class OpponentVecEnv(VecEnv):
    """``num_envs`` two-vehicle environments (:class:`lanechange_mpc.pettingzoo.LaneChangeParallelEnv`):
    the learner's actions drive ``agent``'s vehicle, ``opponent`` drives the other one, and the learner
    sees its own observations and rewards, as in ``LaneChangeMPC-v0`` with that agent.

    The opponent is asked once per step for every environment's action, with the batch of its own
    observations: ``opponent.predict(observations, deterministic=deterministic_opponent)`` returning
    ``(actions, state)`` as stable-baselines3's policies do, so a trained model (or a checkpoint loaded
    with ``PPO.load``) is an opponent as it is. The observations are the environment's own, shape
    ``(num_envs, obs_len)``: an opponent trained behind ``VecNormalize`` or ``VecFrameStack`` needs its
    ``predict`` wrapped to apply them (``vec_normalize.normalize_obs(observations)`` first), and its
    answer must be one action per environment, ``(num_envs, 2)`` (or ``(num_envs,)`` meta-actions). A
    recurrent opponent (a ``predict`` that takes SB3's ``state`` and ``episode_start``, as
    sb3-contrib's ``RecurrentPPO`` does) gets its state carried from step to step, restarting in each
    environment whose episode ended (:class:`lanechange_mpc.policy_memory.PolicyMemory`).

    Same-step autoreset as SB3's own vector environments: a finished episode's last observation is in
    ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` tells a time limit from a
    termination. ``seed(s)`` then ``reset()`` gives environment ``i`` the episodes of a
    ``LaneChangeMPC-v0`` reset with ``seed=s + i``; like the native ``VecEnv``, it takes no reset
    options. Other keywords as for ``gymnasium.make`` (but ``agent``, and the drivers of vehicles that
    agents drive).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self, num_envs: int, opponent: Any, *, agent: str = "ev", deterministic_opponent: bool = True, render_mode: str | None = None, **options: Any
    ) -> None:
        from lanechange_mpc.pettingzoo import LaneChangeParallelEnv

        if agent not in OTHER_AGENT:
            raise ConfigError(f"invalid argument `agent`: {agent!r}; expected 'ev' or 'tv'")
        if not callable(getattr(opponent, "predict", None)):
            raise TypeError(
                f"`opponent` needs stable-baselines3's predict(observations, deterministic) -> (actions, state); {type(opponent).__name__} has none"
            )
        num_envs = env_count(num_envs)
        self.agent, self.opponent_agent = agent, OTHER_AGENT[agent]
        self.opponent, self.deterministic_opponent = opponent, bool(deterministic_opponent)
        self._opponent_memory = PolicyMemory(num_envs)
        self.render_mode = render_mode
        self.envs = [LaneChangeParallelEnv(render_mode=render_mode, **options) for _ in range(num_envs)]
        first = self.envs[0]
        super().__init__(num_envs, first.observation_space(agent), first.action_space(agent))
        # VecEnv.__init__ keeps only the render modes; VecVideoRecorder reads the frame rate from here.
        self.metadata = {**type(self).metadata, **self.metadata}
        self.observation_names = first.observation_names
        self._observations = {a: np.zeros((num_envs, *self.observation_space.shape), dtype=self.observation_space.dtype) for a in OTHER_AGENT}
        self._actions: Any = None

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        # SB3's own adds each sub-environment's index to whatever it is given.
        return super().seed(seed_value(seed))

    def reset(self) -> np.ndarray:
        self.reset_infos = []
        for i, env in enumerate(self.envs):
            obs, infos = env.reset(seed=self._seeds[i])
            self._keep(i, obs)
            self.reset_infos.append(infos[self.agent])
        self._reset_seeds()
        self._reset_options()
        self._opponent_memory.reset()
        return self._observations[self.agent].copy()

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """SB3's reset options: none here, as in the native ``VecEnv`` (:func:`lanechange_mpc._config.refuse_reset_options`)."""
        refuse_reset_options(options, "opponent VecEnv")
        super().set_options(options)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions, self._actions = self._actions, None
        if len(actions) != self.num_envs:
            raise ValueError(f"expected one action per environment ({self.num_envs}), got {len(actions)}")
        opponent_actions = self._opponent_actions()
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = []
        for i, env in enumerate(self.envs):
            obs, reward, terminated, truncated, info = env.step({self.agent: actions[i], self.opponent_agent: opponent_actions[i]})
            info = dict(info[self.agent])
            rewards[i] = reward[self.agent]
            ended, cut = terminated[self.agent], truncated[self.agent]
            info["TimeLimit.truncated"] = cut and not ended
            if ended or cut:
                dones[i] = True
                info["terminal_observation"] = obs[self.agent]
                obs, reset_infos = env.reset()
                self.reset_infos[i] = reset_infos[self.agent]
            self._keep(i, obs)
            infos.append(info)
        self._opponent_memory.episodes_ended(dones)
        return self._observations[self.agent].copy(), rewards, dones, infos

    def _opponent_actions(self) -> np.ndarray:
        # A copy: an opponent that keeps what it is given (a frame stack) must not see the buffer change.
        observations = self._observations[self.opponent_agent].copy()
        actions = np.asarray(self._opponent_memory.answer(self.opponent, observations, self.deterministic_opponent))
        expected = (self.num_envs, *self.action_space.shape)
        if actions.shape != expected:
            raise ValueError(
                f"the opponent answered actions of shape {actions.shape} for a batch of {self.num_envs} observations of the "
                f"{self.opponent_agent.upper()}; expected {expected}, one action per environment"
            )
        return actions

    def _keep(self, i: int, obs: dict[str, np.ndarray]) -> None:
        for a, rows in self._observations.items():
            rows[i] = obs[a]

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render() for env in self.envs]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: VecEnvIndices = None, **kwargs: Any) -> list[Any]:
        return [getattr(self.envs[i], method_name)(*args, **kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [isinstance(self.envs[i], wrapper_class) for i in self._get_indices(indices)]
