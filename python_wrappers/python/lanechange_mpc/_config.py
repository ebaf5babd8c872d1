"""The environments' shared keyword arguments -> the Rust ``AgentEnvConfig`` (JSON)."""

from __future__ import annotations

import argparse
import json
import math
import re
import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from lanechange_mpc import _core
from lanechange_mpc._core import ConfigError

OBSERVATIONS = ("kinematics", "history", "prediction", "history+prediction")
ACTIONS = ("continuous", "meta")
AGENTS = ("ev", "tv")
INFO_LEVELS = ("full", "minimal")
# The Rust core's defaults (`AgentEnvConfig::default()`): written once, there.
_DEFAULTS = json.loads(_core.default_agent_config_json())


def default_driver(agent: str) -> str:
    """The driver of ``agent``'s vehicle when no agent drives it: the paper's GRU-MPC EV and TV-MPC."""
    return _DEFAULTS[f"{agent}_driver"]


@dataclass(frozen=True)
class EnvOptions:
    """Keyword arguments common to ``LaneChangeMPC-v0``, its vector and SB3 forms and the PettingZoo env,
    with their defaults (read from the Rust core's ``AgentEnvConfig::default()``, where they are written
    down once). An unknown keyword raises ``TypeError``
    naming it; a bad value raises a ``ConfigError`` (a ``ValueError``) or ``TypeError`` naming the argument, here
    or, for ``sim_config`` fields, from Rust."""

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
            raise ConfigError(f"invalid argument `action`: {self.action!r}; expected one of {ACTIONS}")
        if self.info not in INFO_LEVELS:
            raise ConfigError(f"invalid argument `info`: {self.info!r}; expected one of {INFO_LEVELS}")
        if self.observation not in OBSERVATIONS:
            raise ConfigError(f"invalid argument `observation`: {self.observation!r}; expected one of {OBSERVATIONS}")
        from lanechange_mpc.drivers import as_driver

        for name in ("ev_driver", "tv_driver"):
            as_driver(getattr(self, name), name)
        # Frozen: NumPy numbers (a value read from an array) are stored as the Python numbers JSON takes.
        object.__setattr__(self, "max_episode_steps", integer_argument("max_episode_steps", self.max_episode_steps))
        for name in ("reward_scale", "collision_penalty", "off_road_penalty"):
            object.__setattr__(self, name, number_argument(name, getattr(self, name)))
        if self.sim_config is not None and not isinstance(self.sim_config, dict):
            raise TypeError(f"argument `sim_config` must be a dict of SimConfig fields, got {type(self.sim_config).__name__}")

    def to_json(self, agents: list[str]) -> str:
        """The config of an environment whose ``agents`` are controlled by the caller (Rust validates the
        rest and names any bad field)."""
        for agent in agents:
            if agent not in AGENTS:
                raise ConfigError(f"invalid argument `agent`: {agent!r}; expected one of {AGENTS}")
        config = {
            "agents": agents,
            "ev_driver": _driver_name(self.ev_driver),
            "tv_driver": _driver_name(self.tv_driver),
            "observation": {"history": "history" in self.observation, "prediction": "prediction" in self.observation},
            "action": self.action,
            "reward": {"scale": self.reward_scale, "collision_penalty": self.collision_penalty, "off_road_penalty": self.off_road_penalty},
            "max_episode_steps": self.max_episode_steps,
            "info": self.info,
            "sim": plain_config(self.sim_config or {}, "sim_config"),
        }
        for name in ("reward_scale", "collision_penalty", "off_road_penalty"):
            value = getattr(self, name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"invalid config field `{name}`: must be a finite number, got {value}")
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


def integer_argument(name: str, value: Any) -> int:
    """Keyword ``name``'s value as a Python int: an int or a NumPy integer (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"argument `{name}` must be an int, got {type(value).__name__} {value!r}")
    return int(value)


def number_argument(name: str, value: Any) -> float:
    """Keyword ``name``'s value as a Python float: an int, a float or a NumPy number (not a bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"argument `{name}` must be a number, got {type(value).__name__} {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ConfigError(f"invalid config field `{name}`: must be a finite number, got {value!r}") from None


def flag_argument(name: str, value: Any) -> bool:
    """Keyword ``name``'s value as a Python bool: ``True``/``False`` or a NumPy bool (a string such as
    ``"no"`` would be truthy)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"argument `{name}` must be a bool, got {type(value).__name__} {value!r}")
    return bool(value)


def config_json(value: Any, path: str = "") -> str:
    """A config (a dict of fields, or a preset name) as the JSON the Rust core reads (see
    :func:`plain_config`)."""
    return json.dumps(plain_config(value, path), allow_nan=False)


def plain_config(value: Any, path: str) -> Any:
    """A nested config with NumPy numbers as Python ones; a value JSON cannot hold or a NaN or infinite
    number is a ``ConfigError`` naming its dotted path below ``path``."""
    plain = _plain(value, path)
    bad = _first_non_finite(plain, path)
    if bad is not None:
        raise ConfigError(f"invalid config field `{bad[0]}`: must be a finite number, got {bad[1]}")
    return plain


def _field(path: str, key: Any) -> str:
    """The dotted path of ``key`` under ``path`` (the top level has no prefix)."""
    return f"{path}.{key}" if path else str(key)


def _plain(value: Any, path: str) -> Any:
    """A nested config with NumPy scalars as the Python values JSON takes (a value read from an array);
    anything JSON cannot hold raises ``ConfigError`` naming its dotted path."""
    if isinstance(value, dict):
        return {key: _plain(v, _field(path, key)) for key, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.generic) and isinstance(value, (np.bool_, np.integer, np.floating)):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise ConfigError(f"invalid config field `{path}`: {type(value).__name__} {value!r} is not a JSON value")


def _first_non_finite(value: Any, path: str) -> tuple[str, float] | None:
    """``(dotted path, value)`` of the first NaN or infinite number in a nested config, else ``None``."""
    if isinstance(value, float) and not math.isfinite(value):
        return path, value
    if isinstance(value, dict):
        items = ((_field(path, key), v) for key, v in value.items())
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
#: The values of the ``scenario`` reset option (``None`` is ``"random"``).
SCENARIOS = ("paper", "random")


class ResetRequest(NamedTuple):
    """A ``reset(options=...)`` checked: its named scenario and the ``scenario_seed`` that picks a
    randomised scenario directly (``None``: drawn from the environment's ``np_random``)."""

    scenario: str | None
    scenario_seed: int | None

    def episode_seed(self, np_random: Any) -> int:
        """The Rust core's episode seed: drawn from ``np_random`` (:func:`episode_seed`; drawn with a
        ``scenario_seed`` too, so that the episodes after it do not depend on whether one was given) unless
        ``scenario_seed`` picks the scenario of ``lanechange evaluate``'s seed directly."""
        drawn = episode_seed(np_random)
        return drawn if self.scenario_seed is None else self.scenario_seed


def reset_request(options: Any, strict: bool = True) -> ResetRequest:
    """``options`` of a ``reset`` checked before the reset changes anything, so a refused reset leaves the
    environment (its episode and its ``np_random``) as it was. Unknown options raise ``ValueError`` (only
    a warning with ``strict=False``: PettingZoo's API test passes arbitrary options); a bad value raises
    ``ConfigError`` naming the option."""
    if options is None:
        options = {}
    if not isinstance(options, dict):
        raise TypeError(f"reset `options` must be a dict or None, got {type(options).__name__}")
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        message = f"unknown reset options {sorted(unknown, key=str)}; supported: {list(RESET_OPTIONS)}"
        if strict:
            raise ValueError(message)
        warnings.warn(message + " (ignored)", stacklevel=3)
    scenario = options.get("scenario")
    if scenario is not None and (not isinstance(scenario, str) or scenario not in SCENARIOS):
        raise ConfigError(f"invalid option `scenario`: must be one of {list(SCENARIOS)} or None, got {scenario!r}")
    seed = options.get("scenario_seed")
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**64:
            raise ConfigError(f"invalid option `scenario_seed`: must be an integer in [0, 2**64), got {seed!r}")
        if scenario == "paper":
            raise ConfigError(
                "invalid option `scenario_seed`: it picks a randomised scenario, and the paper scenario is fixed (leave one of them out)"
            )
        seed = int(seed)
    return ResetRequest(scenario, seed)


def seed_value(seed: Any, what: str = "seed") -> int | None:
    """A ``reset`` seed as Gymnasium's seeding takes it: ``None`` or a Python int (NumPy integers convert;
    a bool, a float or anything else is refused, naming ``what``)."""
    return None if seed is None else integer_argument(what, seed)


def refuse_reset_options(options: Any, form: str) -> None:
    """The vector forms over SB3's ``VecEnv`` take no reset options, as Gymnasium's vector form (the paper
    scenario and ``scenario_seed`` are the single environment's): anything but ``None`` or empty dicts
    is refused, before a reset."""
    given = options if isinstance(options, list) else [options]
    if any(o for o in given):
        raise ValueError(f"the {form} takes no reset options (the paper scenario and scenario_seed are single-env options)")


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


def positive_float_argument(text: str) -> float:
    """An ``argparse`` type: a finite number > 0 (anything else is a usage error, exit code 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {value}")
    return value


def writable_path(text: str) -> Path:
    """An ``argparse`` type: a file path that can be written, checked before any work (so that a long run
    does not end in an unwritable path) by opening it for appending, its folders made for the test; what
    the test made is removed again, so a run refused later leaves nothing behind."""
    path = Path(text)
    made = [p for p in reversed(path.absolute().parents) if not p.exists()]
    existed = path.exists()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a"):
            pass
    except OSError as e:
        raise argparse.ArgumentTypeError(f"cannot write {path}: {e.strerror or e}") from None
    finally:
        if not existed and path.is_file():
            path.unlink()
        for folder in reversed(made):
            if folder.is_dir():
                folder.rmdir()
    return path


def episode_seed(np_random: np.random.Generator) -> int:
    """The Rust core's seed of the episode a reset draws from an environment's ``np_random``: so
    Gymnasium's seeding contract holds (seeded once, a reproducible sequence of episodes), and the vector
    and SB3 forms, keeping one such generator per sub-environment, reset as their sub-environments would
    if they were single environments."""
    return int(np_random.integers(0, 2**63 - 1))


def render_settings(render_mode: str | None, width: Any, height: Any, modes: list[str]) -> tuple[str | None, tuple[int, int]]:
    """``(render_mode, (width, height))`` checked for every form: the mode must be one of ``modes`` (or
    ``None``), each side an int in ``MIN_RENDER_SIDE..=MAX_RENDER_SIDE`` pixels."""
    if render_mode is not None and render_mode not in modes:
        raise ConfigError(f"invalid argument `render_mode`: {render_mode!r}; expected one of {modes} or None")
    size = (integer_argument("render_width", width), integer_argument("render_height", height))
    low, high = _core.MIN_RENDER_SIDE, _core.MAX_RENDER_SIDE
    for name, side in zip(("render_width", "render_height"), size):
        if not low <= side <= high:
            raise ConfigError(f"invalid config field `{name}`: must be in {low}..={high} pixels, got {side}")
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


@dataclass(frozen=True)
class FormOptions:
    """The keywords every form takes besides ``agent``, ``render_mode`` and :class:`EnvOptions`'s: how its
    frames look and whether its infos carry wall-clock times."""

    render_width: int = _core.DEFAULT_RENDER_SIZE[0]
    render_height: int = _core.DEFAULT_RENDER_SIZE[1]
    #: Frames carry a head-up display: time, both speeds, who drives each vehicle, the last reward(s).
    render_hud: bool = False
    #: Adds the MPC drivers' wall-clock ``solve_time_us`` to the infos (off by default, so that the same
    #: seed and actions give identical infos).
    timing_info: bool = False

    def __post_init__(self) -> None:
        for name in ("render_hud", "timing_info"):
            object.__setattr__(self, name, flag_argument(name, getattr(self, name)))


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
    if form.timing_info and env_options.info == "minimal":
        raise ConfigError(
            'invalid argument `timing_info`: it adds the MPC solve times to the full infos, and `info="minimal"` has none (drop one of them)'
        )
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
