"""MPC baselines with stable-baselines3's ``predict`` signature, so ``evaluate_policy`` runs them as is."""

from __future__ import annotations

from typing import Any

import numpy as np

from lanechange_mpc._config import default_driver
from lanechange_mpc._core import ConfigError, driver_names
from lanechange_mpc.drivers import MpcDriver


class MpcPolicy:
    """Drives the agent's vehicle with an MPC driver: a built-in one (one of
    :func:`lanechange_mpc.driver_names`) or the MPC on your own predictor.

    The MPC needs more than the observation (the other vehicle's history, its true future for the oracle),
    so the policy is bound to the environment it acts in: ``predict`` answers for that environment's
    current state whatever observation it is given. A planner that acts in copies builds a policy per copy
    (``MpcPolicy(copy, "gru_mpc")`` takes a registered driver by name) or copies both together
    (``copy.deepcopy((env, policy))``)::

        env = gymnasium.make("LaneChangeMPC-v0")
        policy = MpcPolicy(env, "gru_mpc")                # or MpcPolicy(env, predictor=mine)
        evaluate_policy(policy, env, n_eval_episodes=10)

    :param env: a continuous-action ``LaneChangeMPC-v0`` environment (wrappers allowed).
    :param driver: name of a built-in driver or of one the environment has (``env.unwrapped.mpc_drivers``:
        its own, or one added for a policy before, in a copied or restored environment too), or an
        :class:`lanechange_mpc.MpcDriver`. Default: on a continuous-action environment the driver the
        agent's vehicle has when no agent drives it, the paper's: ``gru_mpc`` for the EV, ``mpc`` (the
        TV-MPC, no safety constraint) for the TV; on a meta-action one ``gru_mpc`` (see below).
    :param predictor: an object with ``predict(request)`` (the :class:`lanechange_mpc.predictors.Predictor`
        protocol): the policy is then ``MpcDriver(predictor, preset=preset)``, under its default name or,
        if the environment has another driver of that name, the first free ``<name>_2``, ``<name>_3``, ...
        (``policy.driver``).
    :param preset: the MPC preset of ``predictor``'s driver (default: the environment's MPC config).
    On a meta-action environment (``action="meta"``) the actions are references for the vehicle's own
    GRU-MPC, so the ``gru_mpc`` baseline is action 0 (``keep``: its task's lane and speed), returned as a
    meta-action; other drivers have no meta-action form.

    :raises ConfigError: for an unknown driver name, or a driver other than ``gru_mpc`` on a meta-action
        environment.
    """

    def __init__(self, env: Any, driver: str | MpcDriver | None = None, *, predictor: Any = None, preset: str | None = None) -> None:
        self.env = env
        self._base = env.unwrapped
        if not (hasattr(self._base, "baseline_action") and isinstance(getattr(self._base, "agent", None), str)):
            raise TypeError(
                f"MpcPolicy acts in one LaneChangeMPC-v0 environment (gymnasium.make's, wrappers allowed), got a {type(self._base).__name__}; "
                "for a vector form's sub-environments, evaluate the driver itself (lanechange_mpc.evaluate.evaluate_drivers)"
            )
        self._meta = getattr(self._base, "action_kind", "continuous") == "meta"
        if driver is None:
            driver = "gru_mpc" if self._meta else default_driver(self._base.agent)
        if self._meta and (driver != "gru_mpc" or predictor is not None):
            raise ConfigError(
                f"a meta-action env's actions are references for the vehicle's own GRU-MPC: only `gru_mpc` (action 0, keep) has a meta-action form, got {driver!r}"
            )
        if predictor is not None:
            driver = _named_apart(MpcDriver(predictor, preset=preset), self._base.mpc_drivers)
        if isinstance(driver, MpcDriver):
            self.driver = self._base.add_driver(driver)
        else:
            valid = [d for d in driver_names() if d != "external"] + [d.name for d in self._base.mpc_drivers]
            if driver not in valid:
                raise ConfigError(f"invalid argument `driver`: {driver!r}; expected one of {valid}, a lanechange_mpc.MpcDriver, or predictor=...")
            self.driver = driver

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """:return: the driver's normalised action (a meta-action index on meta-action envs), batched like
        ``observation`` (a batch of one, as SB3's ``evaluate_policy`` passes for one environment), and no
        recurrent state.

        :raises ValueError: for a batch of more than one observation: the policy answers for its one
            environment's state.
        """
        batched = np.ndim(observation) == 2
        if batched and np.shape(observation)[0] != 1:
            raise ValueError(
                f"MpcPolicy answers for the state of its one environment, so for one observation or a batch of one; got shape "
                f"{np.shape(observation)} (for many environments, a policy per environment, or lanechange_mpc.evaluate.evaluate_drivers)"
            )
        action = np.int64(0) if self._meta else self._base.baseline_action(self.driver)
        return (np.asarray(action)[None, ...], None) if batched else (action, None)


def _named_apart(driver: MpcDriver, registered: tuple[Any, ...]) -> MpcDriver:
    """``driver`` under its default name, or, when the environment has another driver of that name (one on
    another object of the predictor's class: a second checkpoint, a policy made again with a new
    instance), under the first free ``<name>_2``, ``<name>_3``, ...: each policy then acts with its own
    predictor. A registered driver on this very object (or its copy) is reused."""
    base, k = driver.name, 1
    while True:
        same = next((d for d in registered if d.name == driver.name), None)
        if same is None or same.stands_for(driver):
            return driver
        k += 1
        driver.name = f"{base}_{k}"
