"""Keyword arguments of the environments -> the Rust ``AgentEnvConfig`` (JSON)."""

from __future__ import annotations

import json
from typing import Any

OBSERVATIONS = ("kinematics", "history", "prediction", "history+prediction")


def agent_env_config(
    *,
    agents: list[str],
    ev_driver: str = "gru_mpc",
    tv_driver: str = "mpc",
    observation: str = "kinematics",
    reward_scale: float = 0.01,
    collision_penalty: float = 100.0,
    off_road_penalty: float = 100.0,
    max_episode_steps: int = 50,
    sim_config: dict[str, Any] | None = None,
) -> str:
    """Validate the Python-side arguments and return the config as JSON (Rust validates the rest and
    names any bad field)."""
    if observation not in OBSERVATIONS:
        raise ValueError(f"invalid argument `observation`: {observation!r}; expected one of {OBSERVATIONS}")
    for name, value in [("ev_driver", ev_driver), ("tv_driver", tv_driver)]:
        if not isinstance(value, str):
            raise TypeError(f"argument `{name}` must be a driver name (str), got {type(value).__name__}")
    if not isinstance(max_episode_steps, int) or isinstance(max_episode_steps, bool):
        raise TypeError(f"argument `max_episode_steps` must be an int, got {type(max_episode_steps).__name__}")
    if sim_config is not None and not isinstance(sim_config, dict):
        raise TypeError(f"argument `sim_config` must be a dict of SimConfig fields, got {type(sim_config).__name__}")
    config = {
        "agents": agents,
        "ev_driver": ev_driver,
        "tv_driver": tv_driver,
        "observation": {"history": "history" in observation, "prediction": "prediction" in observation},
        "reward": {"scale": reward_scale, "collision_penalty": collision_penalty, "off_road_penalty": off_road_penalty},
        "max_episode_steps": max_episode_steps,
        "sim": sim_config or {},
    }
    try:
        return json.dumps(config, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"invalid environment argument: {e}") from e
