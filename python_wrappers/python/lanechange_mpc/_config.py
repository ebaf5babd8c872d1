"""The environments' shared keyword arguments -> the Rust ``AgentEnvConfig`` (JSON)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

OBSERVATIONS = ("kinematics", "history", "prediction", "history+prediction")
AGENTS = ("ev", "tv")


@dataclass(frozen=True)
class EnvOptions:
    """Keyword arguments common to ``LaneChangeMPC-v0``, its vector and SB3 forms and the PettingZoo env,
    with their defaults (the one place they are written down). An unknown keyword raises ``TypeError``
    naming it; a bad value raises ``ValueError``/``TypeError`` here or, for ``sim_config`` fields, a
    ``ConfigError`` naming the field from Rust."""

    ev_driver: str = "gru_mpc"
    tv_driver: str = "mpc"
    observation: str = "kinematics"
    reward_scale: float = 0.01
    collision_penalty: float = 100.0
    off_road_penalty: float = 100.0
    max_episode_steps: int = 50
    sim_config: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"invalid argument `observation`: {self.observation!r}; expected one of {OBSERVATIONS}")
        for name in ("ev_driver", "tv_driver"):
            value = getattr(self, name)
            if not isinstance(value, str):
                raise TypeError(f"argument `{name}` must be a driver name (str), got {type(value).__name__}")
        if not isinstance(self.max_episode_steps, int) or isinstance(self.max_episode_steps, bool):
            raise TypeError(f"argument `max_episode_steps` must be an int, got {type(self.max_episode_steps).__name__}")
        if self.sim_config is not None and not isinstance(self.sim_config, dict):
            raise TypeError(f"argument `sim_config` must be a dict of SimConfig fields, got {type(self.sim_config).__name__}")

    def to_json(self, agents: list[str]) -> str:
        """The config of an environment whose ``agents`` are controlled by the caller (Rust validates the
        rest and names any bad field)."""
        for agent in agents:
            if agent not in AGENTS:
                raise ValueError(f"invalid argument `agent`: {agent!r}; expected one of {AGENTS}")
        config = {
            "agents": agents,
            "ev_driver": self.ev_driver,
            "tv_driver": self.tv_driver,
            "observation": {"history": "history" in self.observation, "prediction": "prediction" in self.observation},
            "reward": {"scale": self.reward_scale, "collision_penalty": self.collision_penalty, "off_road_penalty": self.off_road_penalty},
            "max_episode_steps": self.max_episode_steps,
            "sim": self.sim_config or {},
        }
        try:
            return json.dumps(config, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise ValueError(f"invalid environment argument: {e}") from e
