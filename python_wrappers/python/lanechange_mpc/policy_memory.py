"""Asking a policy for actions step after step, as stable-baselines3's ``evaluate_policy`` does: with a
recurrent policy's state carried from one answer to the next and restarted with each episode. Every loop
of the package that drives a vehicle with a learned policy asks it through :class:`PolicyMemory` (the
opponent vector environment, the learned agents' and the self-play pairs' evaluations)."""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np


def takes_recurrent_state(predict: Any) -> bool:
    """Whether ``predict`` takes stable-baselines3's ``state`` and ``episode_start`` keywords (every SB3
    model's does; a recurrent policy, sb3-contrib's ``RecurrentPPO``, needs them to carry its memory)."""
    try:
        parameters = inspect.signature(predict).parameters
    except (TypeError, ValueError):
        return False
    # By name only: a wrapper's ``**kwargs`` may forward to a predict that takes neither.
    return "state" in parameters and "episode_start" in parameters


class PolicyMemory:
    """What a policy answering for a batch of environments, step after step, must be told besides the
    observations: a recurrent policy's state, carried from one answer to the next as stable-baselines3's
    ``evaluate_policy`` carries it (the state the last answer returned goes with the next question), and
    ``episode_start[i]``, true on the first step of environment ``i``'s episode (after a reset, or after
    the step that ended the one before), where a recurrent policy starts from its initial state. A
    ``predict(observations, deterministic)`` without those keywords is asked as it is."""

    def __init__(self, num_envs: int) -> None:
        self.state: Any = None
        self.episode_start = np.ones(num_envs, dtype=bool)
        self._policy: Any = None
        self._recurrent = False

    def reset(self) -> None:
        """Every environment starts a new episode."""
        self.state = None
        self.episode_start[:] = True

    def answer(self, policy: Any, observations: np.ndarray, deterministic: bool) -> Any:
        """``policy``'s actions for this step's observations: one row per environment, or for a memory of
        one environment its observation alone (as SB3's ``predict`` takes either), which is passed on as
        it is."""
        if policy is not self._policy:
            # Another policy knows nothing of the last one's state: it starts afresh everywhere.
            self._policy, self._recurrent = policy, takes_recurrent_state(policy.predict)
            self.reset()
        if self._recurrent:
            actions, self.state = policy.predict(observations, state=self.state, episode_start=self.episode_start.copy(), deterministic=deterministic)
        else:
            actions, _ = policy.predict(observations, deterministic=deterministic)
        self.episode_start[:] = False
        return actions

    def episodes_ended(self, dones: np.ndarray) -> None:
        """The environments where ``dones`` is true start a new episode at the next answer."""
        self.episode_start |= np.asarray(dones, dtype=bool)
