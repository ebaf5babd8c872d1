"""MPC baselines with stable-baselines3's ``predict`` signature, so ``evaluate_policy`` runs them as is."""

from __future__ import annotations

from typing import Any

import numpy as np


class MpcPolicy:
    """Drives the agent's vehicle with a built-in driver (``gru_mpc``, ``cv_mpc``, ``oracle_mpc``, ``mpc``, ...).

    The MPC needs more than the observation (the other vehicle's history, its true future for the oracle),
    so the policy is bound to the environment it acts in::

        env = gymnasium.make("LaneChangeMPC-v0")
        policy = MpcPolicy(env, "gru_mpc")
        evaluate_policy(policy, env, n_eval_episodes=10)

    :param env: a ``LaneChangeMPC-v0`` environment (wrappers allowed).
    :param driver: name of the built-in driver.
    """

    def __init__(self, env: Any, driver: str = "gru_mpc") -> None:
        self.env = env
        self.driver = driver
        self._base = env.unwrapped
        if not hasattr(self._base, "baseline_action"):
            raise TypeError("MpcPolicy needs a LaneChangeMPC-v0 environment")

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """:return: the driver's normalised action, batched like ``observation``, and no recurrent state."""
        action = self._base.baseline_action(self.driver)
        if np.asarray(observation).ndim == 2:
            return action[None, :], None
        return action, None
