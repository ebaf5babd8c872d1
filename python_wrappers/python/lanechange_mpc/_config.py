"""The environments' shared keyword arguments -> the Rust ``AgentEnvConfig`` (JSON)."""

from __future__ import annotations

import argparse
import json
import math
import re
import warnings
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from lanechange_mpc import _core
from lanechange_mpc._core import ConfigError

OBSERVATIONS = ("kinematics", "history", "prediction", "history+prediction")
ACTIONS = ("continuous", "meta")
AGENTS = ("ev", "tv")
INFO_LEVELS = ("full", "minimal")
# The Rust core's defaults (`AgentEnvConfig::default()`): written once, there.
_DEFAULTS = json.loads(_core.default_agent_config_json())


@dataclass(frozen=True)
class EnvOptions:
    """Keyword arguments common to ``LaneChangeMPC-v0``, its vector and SB3 forms and the PettingZoo env,
    with their defaults (read from the Rust core's ``AgentEnvConfig::default()``, where they are written
    down once). An unknown keyword raises ``TypeError``
    naming it; a bad value raises ``ValueError``/``TypeError`` here or, for ``sim_config`` fields, a
    ``ConfigError`` naming the field from Rust."""

    #: A built-in driver name or a :class:`lanechange_mpc.MpcDriver` (an MPC on your own predictor).
    ev_driver: Any = _DEFAULTS["ev_driver"]
    tv_driver: Any = _DEFAULTS["tv_driver"]
    observation: str = "kinematics"
    action: str = _DEFAULTS["action"]
    reward_scale: float = _DEFAULTS["reward"]["scale"]
    collision_penalty: float = _DEFAULTS["reward"]["collision_penalty"]
    off_road_penalty: float = _DEFAULTS["reward"]["off_road_penalty"]
    max_episode_steps: int = _DEFAULTS["max_episode_steps"]
    #: ``"full"`` (every field of the step's record) or ``"minimal"`` (the outcome flags ``collision``,
    #: ``ev_off_road``, ``tv_off_road``: what a training loop needs, at a fraction of the cost).
    info: str = _DEFAULTS["info"]
    sim_config: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise ValueError(f"invalid argument `action`: {self.action!r}; expected one of {ACTIONS}")
        if self.info not in INFO_LEVELS:
            raise ValueError(f"invalid argument `info`: {self.info!r}; expected one of {INFO_LEVELS}")
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"invalid argument `observation`: {self.observation!r}; expected one of {OBSERVATIONS}")
        from lanechange_mpc.drivers import as_driver

        for name in ("ev_driver", "tv_driver"):
            as_driver(getattr(self, name), name)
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
            "ev_driver": _driver_name(self.ev_driver),
            "tv_driver": _driver_name(self.tv_driver),
            "observation": {"history": "history" in self.observation, "prediction": "prediction" in self.observation},
            "action": self.action,
            "reward": {"scale": self.reward_scale, "collision_penalty": self.collision_penalty, "off_road_penalty": self.off_road_penalty},
            "max_episode_steps": self.max_episode_steps,
            "info": self.info,
            "sim": self.sim_config or {},
        }
        for name in ("reward_scale", "collision_penalty", "off_road_penalty"):
            value = getattr(self, name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"invalid config field `{name}`: must be a finite number, got {value}")
        bad = _first_non_finite(config["sim"], "sim_config")
        if bad is not None:
            raise ConfigError(f"invalid config field `{bad[0]}`: must be a finite number, got {bad[1]}")
        try:
            return json.dumps(config, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"invalid environment argument: {e}") from e

    def drivers(self) -> list[Any]:
        """The :class:`lanechange_mpc.MpcDriver` values among the driver keywords."""
        return [d for d in (self.ev_driver, self.tv_driver) if not isinstance(d, str)]


#: The Rust config's paths of the fields the keywords set, as the keywords spell them.
_KEYWORD_PATHS = (
    ("`sim.", "`sim_config."),
    ("`reward.scale`", "`reward_scale`"),
    ("`reward.collision_penalty`", "`collision_penalty`"),
    ("`reward.off_road_penalty`", "`off_road_penalty`"),
)


def in_keyword_terms(error: ConfigError) -> ConfigError:
    """``error`` of the Rust core's config as the keywords that set it are spelled (``sim_config.road...``,
    ``reward_scale``), without the JSON positions of the document the keywords were written into."""
    message = re.sub(r" at line \d+ column \d+", "", str(error))
    for rust, keyword in _KEYWORD_PATHS:
        message = message.replace(rust, keyword)
    return ConfigError(message)


def _driver_name(driver: Any) -> str:
    return driver if isinstance(driver, str) else driver.name


def _first_non_finite(value: Any, path: str) -> tuple[str, float] | None:
    """``(dotted path, value)`` of the first NaN or infinite number in a nested config, else ``None``."""
    if isinstance(value, float) and not math.isfinite(value):
        return path, value
    if isinstance(value, dict):
        items = ((f"{path}.{key}", v) for key, v in value.items())
    elif isinstance(value, (list, tuple)):
        items = ((f"{path}[{i}]", v) for i, v in enumerate(value))
    else:
        return None
    for child_path, child in items:
        found = _first_non_finite(child, child_path)
        if found is not None:
            return found
    return None


RESET_OPTIONS = ("scenario", "scenario_seed")


def episode_from_reset(np_random: Any, options: dict[str, Any] | None, strict: bool = True) -> tuple[int, str | None]:
    """The Rust core's episode seed and named scenario for a ``reset(options=...)``: the seed is drawn
    from ``np_random`` (so Gymnasium's seeding contract holds: seeded once, a reproducible sequence of
    episodes) unless ``scenario_seed`` picks the scenario of ``lanechange evaluate``'s seed directly.
    Unknown options raise ``ValueError`` (only a warning with ``strict=False``: PettingZoo's API test passes
    arbitrary options); a bad ``scenario_seed`` raises ``ConfigError``."""
    options = options or {}
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        message = f"unknown reset options {sorted(unknown)}; supported: {list(RESET_OPTIONS)}"
        if strict:
            raise ValueError(message)
        warnings.warn(message + " (ignored)", stacklevel=3)
    seed = int(np_random.integers(0, 2**63 - 1))
    if "scenario_seed" in options:
        seed = options["scenario_seed"]
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**64:
            raise ConfigError(f"invalid config field `scenario_seed`: must be an integer in [0, 2**64), got {seed!r}")
        seed = int(seed)
    return seed, options.get("scenario")


def env_count(num_envs: Any) -> int:
    """``num_envs`` checked: an int (not a bool) in ``1..=MAX_NUM_ENVS``."""
    if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool):
        raise TypeError(f"argument `num_envs` must be an int, got {type(num_envs).__name__}")
    if not 1 <= num_envs <= _core.MAX_NUM_ENVS:
        raise ConfigError(f"invalid argument `num_envs`: must be in 1..={_core.MAX_NUM_ENVS}, got {num_envs}")
    return int(num_envs)


def int_argument(low: int, high: int) -> Any:
    """An ``argparse`` type: an int in ``low..=high`` (anything else is a usage error, exit code 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low}..={high}, got {value}")
        return value

    return parse


def first_episode_seed(seed: int) -> int:
    """The Rust core's episode seed of the first episode after ``reset(seed=seed)`` of a single
    environment (drawn from Gymnasium's ``np_random(seed)``): the vector and SB3 forms give sub-environment
    ``i`` the episode of a single environment reset with ``seed + i``."""
    from gymnasium.utils import seeding

    generator, _ = seeding.np_random(seed)
    return int(generator.integers(0, 2**63 - 1))


def render_settings(render_mode: str | None, width: Any, height: Any, modes: list[str]) -> tuple[str | None, tuple[int, int]]:
    """``(render_mode, (width, height))`` checked for every form: the mode must be one of ``modes`` (or
    ``None``), each side in ``1..=MAX_RENDER_SIDE`` pixels."""
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"invalid argument `render_mode`: {render_mode!r}; expected one of {modes} or None")
    size = (int(width), int(height))
    if not all(1 <= side <= _core.MAX_RENDER_SIDE for side in size):
        raise ConfigError(f"invalid config field `render_width`/`render_height`: each must be in 1..={_core.MAX_RENDER_SIDE}, got {size}")
    return render_mode, size


def hud_lines(state: dict[str, Any], agents: list[str], rewards: list[float | None]) -> list[str]:
    """The frames' head-up display: time, each vehicle's speed and who drives it (the agent or the named
    built-in driver), and the agents' last rewards (none before the first step)."""
    lines = [f"t = {state['time_s']:.1f} s"]
    for vehicle in ("ev", "tv"):
        driver = "agent" if vehicle in agents else state[f"{vehicle}_driver"]
        lines.append(f"{vehicle.upper()} {state[f'{vehicle}_state'][3]:5.2f} m/s  {driver}")
    for agent, reward in zip(agents, rewards):
        if reward is not None:
            lines.append(f"reward ({agent.upper()}) {reward:+.3f}")
    return lines


def tile_frames(frames: list[np.ndarray]) -> np.ndarray:
    """Frames of equal size in a near-square grid (row-major; empty cells black)."""
    count = len(frames)
    columns = int(math.ceil(math.sqrt(count)))
    rows = int(math.ceil(count / columns))
    height, width, channels = frames[0].shape
    grid = np.zeros((rows * height, columns * width, channels), dtype=frames[0].dtype)
    for i, frame in enumerate(frames):
        r, c = divmod(i, columns)
        grid[r * height : (r + 1) * height, c * width : (c + 1) * width] = frame
    return grid


@dataclass(frozen=True)
class FormOptions:
    """The keywords every form takes besides ``agent``, ``render_mode`` and :class:`EnvOptions`'s: how its
    frames look and whether its infos carry wall-clock times."""

    render_width: int = 640
    render_height: int = 200
    #: Frames carry a head-up display: time, both speeds, who drives each vehicle, the last reward(s).
    render_hud: bool = False
    #: Adds the MPC drivers' wall-clock ``solve_time_us`` to the infos (off by default, so that the same
    #: seed and actions give identical infos).
    timing_info: bool = False


@dataclass(frozen=True)
class FormSetup:
    """What every environment form (single, vector, SB3, PettingZoo) derives from its keywords."""

    options: EnvOptions
    form: FormOptions
    #: ``render_mode`` checked against the form's modes, and the frame size ``(width, height)`` in pixels.
    render_mode: str | None
    render_size: tuple[int, int]
    #: The Rust ``AgentEnvConfig`` as JSON.
    config_json: str
    #: One vehicle's action space and, for meta-actions, the action names (else empty).
    action_space: Any
    action_names: list[str]
    #: The :class:`lanechange_mpc.MpcDriver` values the config names.
    drivers: list[Any]


def form_setup(agents: list[str], options: dict[str, Any], render_mode: str | None, render_modes: list[str]) -> FormSetup:
    """Validates the keywords and derives the config, action space and render settings for a form whose
    agents drive ``agents``. Unknown keywords raise ``TypeError`` listing the valid ones; a driver keyword
    for a vehicle an agent drives raises ``ConfigError`` (it would be ignored)."""
    from lanechange_mpc._actions import META_ACTIONS, single_action_space

    env_names = [f.name for f in fields(EnvOptions)]
    form_names = [f.name for f in fields(FormOptions)]
    unknown = sorted(set(options) - set(env_names) - set(form_names))
    if unknown:
        # The driver keyword of a vehicle an agent drives is refused below, so it is not listed as valid.
        drivable = [n for n in env_names if n not in {f"{a}_driver" for a in agents}]
        valid = (["agent"] if len(agents) == 1 else []) + ["render_mode", *form_names, *drivable]
        raise TypeError(f"unknown keyword argument(s) {unknown}; valid: {valid}")
    for vehicle in agents:
        key = f"{vehicle}_driver"
        if key in options:
            raise ConfigError(f"invalid argument `{key}`: the agent drives the {vehicle.upper()}, so it has no driver; drop `{key}`")
    form = FormOptions(**{k: v for k, v in options.items() if k in form_names})
    render_mode, render_size = render_settings(render_mode, form.render_width, form.render_height, render_modes)
    env_options = EnvOptions(**{k: v for k, v in options.items() if k in env_names})
    names = list(META_ACTIONS) if env_options.action == "meta" else []
    return FormSetup(
        env_options,
        form,
        render_mode,
        render_size,
        env_options.to_json(agents),
        single_action_space(env_options.action),
        names,
        env_options.drivers(),
    )


def observation_spec(core: Any) -> tuple[Any, list[str]]:
    """One agent's observation ``Box`` and entry names, from a Rust ``AgentEnv`` or ``BatchEnv``."""
    from gymnasium import spaces

    low, high, names = core.obs_spec()
    return spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32), names
