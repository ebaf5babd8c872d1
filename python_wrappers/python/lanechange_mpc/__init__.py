"""LaneChangeMPC: a Rust-core two-vehicle highway lane-change simulation with the MPC of
Dang et al. 2023 ("Incorporating Target Vehicle Trajectories Predicted by Deep Learning Into Model
Predictive Controlled Vehicles")."""

from __future__ import annotations

import importlib
import json
import pkgutil
from typing import Any

from lanechange_mpc import _core, predictors
from lanechange_mpc._config import EnvOptions
from lanechange_mpc._core import (
    ConfigError,
    DriverError,
    EpisodeStateError,
    InternalError,
    InvalidActionError,
    Mpc,
    MpcBatchSolution,
    MpcSolution,
    __version__,
    driver_names,
    mpc_presets,
    paper_scenario_json,
)
from lanechange_mpc.drivers import MpcDriver

__all__ = [
    "ConfigError",
    "DriverError",
    "InternalError",
    "EnvOptions",
    "EpisodeStateError",
    "InvalidActionError",
    "Mpc",
    "MpcBatchSolution",
    "MpcDriver",
    "MpcSolution",
    "__version__",
    "default_config",
    "driver_names",
    "mpc_presets",
    "paper_scenario",
    "paper_scenario_json",
    "parallel_env",
    "predictors",
    "register_envs",
]

ENV_ID = "LaneChangeMPC-v0"


def default_config() -> dict[str, Any]:
    """Every ``SimConfig`` field with its default (the paper's numbers), as the dict ``sim_config`` takes:
    road, footprint, vehicle, both MPCs (horizon, weights, bounds, safety, solver backend), scenario
    distribution, timing. ``gymnasium.make("LaneChangeMPC-v0", sim_config=default_config())`` is the
    default environment. Limits (rejected with the field named): at most 10,000 RK4 substeps per
    control period, an MPC ``dt`` left unset (it follows ``control_period_s``) or equal to it, horizon 1..200, lanes 1..10 of at most 20 m,
    speed bounds at most 150 m/s, weights at most 1e6, slack penalties at most 1e8."""
    return json.loads(_core.default_sim_config_json())


def register_envs() -> None:
    """Register ``LaneChangeMPC-v0`` with Gymnasium (idempotent, so subprocess vector envs can call it).
    No ``max_episode_steps``: the environment truncates its episodes itself, so ``gymnasium.make`` wraps no
    ``TimeLimit`` whose step count a restored state would miss."""
    import gymnasium

    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="lanechange_mpc.env:LaneChangeEnv",
        vector_entry_point="lanechange_mpc.vector:make_vector_env",
    )


def parallel_env(**kwargs: Any):
    """The PettingZoo two-agent environment (see :mod:`lanechange_mpc.pettingzoo`)."""
    from lanechange_mpc.pettingzoo import parallel_env as make

    return make(**kwargs)


register_envs()


def paper_scenario(ev_driver: str = "gru_mpc", steps: int = 11, config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the paper's scenario and return its trajectory.

    :param ev_driver: EV driver, one of :func:`driver_names` with a safety constraint (``"gru_mpc"``,
        ``"cv_mpc"``, ``"oracle_mpc"``).
    :param steps: number of 0.2 s control periods (the paper shows 11).
    :param config: optional simulation config; missing fields take the paper's values.
    :return: the trajectory (keys ``dt``, ``ev_states``, ``tv_states``, ``ev_inputs``, ``tv_predictions``,
        ``collision``, ``min_ellipse_value``, ...).
    :raises ValueError: for an unknown driver or an invalid config (the message names the field).
    """
    text = paper_scenario_json(ev_driver, steps, None if config is None else json.dumps(config))
    return json.loads(text)


#: The public submodules, imported on first use (``lanechange_mpc.env.LaneChangeEnv`` after a plain
#: ``import lanechange_mpc``) so that importing the package stays as cheap as its core.
_SUBMODULES = frozenset(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def __getattr__(name: str) -> Any:
    if name not in _SUBMODULES:
        raise AttributeError(f"module 'lanechange_mpc' has no attribute {name!r}")
    try:
        return importlib.import_module(f"lanechange_mpc.{name}")
    except ModuleNotFoundError as e:
        # An optional dependency (stable-baselines3, ray) is missing: hasattr() says False, and the
        # message says what to install.
        raise AttributeError(f"lanechange_mpc.{name} needs the package {e.name!r}, which is not installed") from e


def __dir__() -> list[str]:
    return sorted({*globals(), *_SUBMODULES})
