"""The core every environment form (single, vector, SB3 ``VecEnv``, PettingZoo) builds on: set-up from
keywords, the Rust core and the drivers it was built with, action dispatch, and state copies
(``get_state()`` / ``set_state()``, pickling, ``copy.deepcopy``). Truncation is the Rust core's."""

from __future__ import annotations

import copy
from typing import Any, NamedTuple, NoReturn

import numpy as np
from gymnasium.spaces import Box, Discrete, MultiDiscrete, Space
from gymnasium.utils import seeding

from lanechange_mpc import _core
from lanechange_mpc._actions import META_ACTIONS, action_array, meta_indices
from lanechange_mpc._config import FormSetup, episode_seed, form_setup, in_keyword_terms
from lanechange_mpc.drivers import MpcDriver, answers_in_batches, warn_if_batches_go_unused

#: Version of the snapshots :meth:`RustForm.get_state` returns; :meth:`RustForm.set_state` refuses others.
STATE_VERSION = 5


class RustForm:
    """Subclasses call :meth:`_build` in ``__init__`` and list in ``_EPISODE_ATTRIBUTES`` the Python
    attributes that change while the environment runs (e.g. its ``np_random``), each with the types a
    snapshot's value may have."""

    _EPISODE_ATTRIBUTES: dict[str, tuple[type, ...]] = {}
    #: Which form this is, in its snapshots (a subclass keeps its form's, so it restores their snapshots).
    _FORM: str = ""
    #: Attributes never copied (display handles); a copy recreates them on demand.
    _TRANSIENT_ATTRIBUTES: tuple[str, ...] = ("_figure", "_image")

    def _build(
        self, agents: list[str], options: dict[str, Any], render_mode: str | None, *, num_envs: int | None = None, autoreset: str = "next_step"
    ) -> FormSetup:
        """Validates the keywords (``options``: :class:`~lanechange_mpc.EnvOptions`' and
        :class:`~lanechange_mpc._config.FormOptions`') and creates the Rust core: one ``AgentEnv`` for
        ``agents``, or a ``BatchEnv`` of ``num_envs`` single-agent environments with ``autoreset``. Sets
        the render settings every form shares (``render_mode``, ``render_size``, ``render_hud``)."""
        setup = form_setup(agents, options, render_mode, type(self).metadata["render_modes"])
        self.render_mode, self.render_size = setup.render_mode, setup.render_size
        #: Frames carry a head-up display: time, both speeds, who drives each vehicle, the last reward(s).
        self.render_hud = bool(setup.form.render_hud)
        self.action_kind = setup.options.action
        #: Names of the discrete actions with ``action="meta"`` (empty for continuous actions).
        self.action_names = setup.action_names
        self._timing_info = bool(setup.form.timing_info)
        self._batch = num_envs is not None
        #: A batch's per sub-environment generators of its explicit resets (see :meth:`_reset_batch`), as
        #: their PCG64 positions (:func:`_pcg64_position`), a row each, all zero until the first reset: a
        #: copy costs a small array.
        self._episode_generators = np.zeros((int(num_envs) if self._batch else 0, _PCG64_WORDS), dtype=np.uint64)
        #: The :class:`lanechange_mpc.MpcDriver` values the core builds drivers from (config and baselines):
        #: a list, or for a batch one list per sub-environment (see :func:`per_environment`).
        self._drivers = per_environment(list(setup.drivers), int(num_envs)) if self._batch else list(setup.drivers)
        #: The name of the driver of the vehicle no agent drives, if it is an :class:`MpcDriver` (the
        #: keyword of that vehicle; one for the agent's own vehicle is refused): a vector environment asks
        #: its predictor once per step when it answers in batches (see :meth:`_step_batch`).
        self._driven_driver = _driven_driver_name(setup.options, agents) if self._batch else None
        driven = next((d for d in setup.drivers if d.name == self._driven_driver), None)
        if driven is not None:
            warn_if_batches_go_unused(driven, stacklevel=3)
        specs = self._specs(self._drivers)
        try:
            if self._batch:
                self._core = _core.BatchEnv(setup.config_json, int(num_envs), autoreset, self._timing_info, specs)
            else:
                self._core = _core.AgentEnv(setup.config_json, self._timing_info, specs)
        except _core.ConfigError as e:
            raise in_keyword_terms(e) from None
        return setup

    def _open_core(self) -> Any:
        """The Rust core; after ``close()`` an ``EpisodeStateError``."""
        if self._core is None:
            raise _core.EpisodeStateError("the environment is closed")
        return self._core

    def _reset_batch(self, seeds: list[int | None]) -> np.ndarray:
        """Resets every sub-environment of a ``BatchEnv`` core (``seeds`` checked by :func:`seed_value`) as
        Gymnasium's and SB3's own vector forms reset theirs: sub-environment ``i`` keeps the generator of a
        single environment, seeded by ``seeds[i]`` when that is given and from fresh entropy at its first
        unseeded reset, and plays the episode that single environment's reset would draw from it (so
        ``reset(seed=s)`` then ``reset()`` plays what a single environment's ``reset(seed=s + i)`` then
        ``reset()`` does). Episodes after an autoreset come from the Rust core's own streams."""
        positions = self._episode_generators
        episodes = []
        for i, seed in enumerate(seeds):
            if seed is not None or not positions[i, 0]:
                generator, _ = seeding.np_random(seed)
            else:
                generator = _pcg64_at(positions[i])
            episodes.append(episode_seed(generator))
            positions[i] = _pcg64_position(generator)
        return self._open_core().reset(episodes)

    def _step_agents(self, actions: list[Any], what: list[str]) -> tuple:
        """One step of an ``AgentEnv`` core with one action per agent (``what`` names each in errors)."""
        core = self._open_core()
        if self.action_kind == "meta":
            return core.step_meta([meta_indices(a, 1, w)[0] for a, w in zip(actions, what)])
        return core.step([_pair(a, w) for a, w in zip(actions, what)])

    def _step_one(self, action: Any) -> tuple:
        """One step of a single-agent ``AgentEnv`` core: ``(obs, reward, terminated, truncated, info)``. The
        common actions (a float32/float64 array of shape ``(2,)``, an int meta-action) go straight to Rust,
        which rejects NaN, infinity and out-of-range indices; anything else is converted or refused here."""
        core = self._open_core()
        if self.action_kind == "meta":
            if isinstance(action, (int, np.integer)) and not isinstance(action, bool) and 0 <= action < len(META_ACTIONS):
                return core.step_meta_one(int(action))
            return core.step_meta_one(meta_indices(action, 1, "meta-action")[0])
        if (
            type(action) is not np.ndarray
            or action.shape != (2,)
            or action.dtype.char not in "fd"
            or not action.dtype.isnative
            or not action.flags.c_contiguous
        ):
            action = np.ascontiguousarray(action_array(action, (2,), "action"))
        return core.step_one(action)

    def _step_batch(self, actions: Any) -> tuple:
        """One step of a ``BatchEnv`` core with an action per sub-environment."""
        core = self._open_core()
        n = core.num_envs
        batched = self._batched_predictor()
        if self.action_kind == "meta":
            return core.step_meta(meta_indices(actions, n, "actions"), batched)
        if type(actions) is np.ndarray and actions.shape == (n, 2) and actions.dtype.kind == "f":
            # The common case goes straight to Rust, which rejects NaN and infinity naming the environment.
            return core.step(actions if actions.dtype == np.float64 else actions.astype(np.float64), batched)
        return core.step(action_array(actions, (n, 2), "actions"), batched)

    def _batched_predictor(self) -> tuple[Any, str] | None:
        """``(predictor, driver name)`` when the driven vehicle's drivers are asked in one batched call per
        step: their predictor (sub-environment 0's, the one object they all call) answers in batches.
        Looked up at each step, as a restored state brings its own drivers."""
        if self._driven_driver is None:
            return None
        driver = next((d for d in self._drivers[0] if d.name == self._driven_driver), None)
        return (driver.predictor, driver.name) if driver is not None and answers_in_batches(driver.predictor) else None

    def _batch_frames(self, indices: Any) -> list[np.ndarray]:
        """Frames of the batch's sub-environments ``indices`` (with the HUD when ``render_hud``)."""
        from lanechange_mpc._config import hud_lines

        core = self._open_core()
        rewards = getattr(self, "_last_rewards", None)
        frames = []
        for i in indices:
            hud = hud_lines(core.vehicle_states([i])[0], [self.agent], [None if rewards is None else float(rewards[i])]) if self.render_hud else []
            frames.append(core.render_rgb(i, *self.render_size, hud))
        return frames

    @property
    def mpc_drivers(self) -> tuple[Any, ...]:
        """The :class:`lanechange_mpc.MpcDriver` values this environment drives with and answers baseline
        actions with, so their ``predictor`` is the object it calls: the one given, or, in a copy or a
        restored state, the copy's own (which a handle to the object given no longer reaches). A vector
        environment has one tuple per sub-environment."""
        if self._batch:
            return tuple(tuple(env_drivers) for env_drivers in self._drivers)
        return tuple(self._drivers)

    def _check_continuous_actions(self) -> None:
        """``baseline_action`` gives continuous actions, which a meta-action environment does not take."""
        if self.action_kind == "meta":
            raise _core.ConfigError(
                "a meta-action env's actions are references for each vehicle's own GRU-MPC: baseline_action gives "
                "continuous actions, which it does not take; MpcPolicy(env) gives the meta-action baseline, keep (0): the "
                "vehicle's own GRU-MPC on its current reference"
            )

    def _register_driver(self, driver: Any) -> None:
        """Adds an :class:`lanechange_mpc.MpcDriver` for baseline actions (kept for state copies). A driver
        of a registered name counts as that one if it has the same MPC config and kind and the registered
        one calls its predictor object or a copy of it (a copied environment's drivers call copies of the
        caller's); any other is refused, naming it, since answering with the registered one would answer
        with another predictor (two checkpoints of one model class share a name)."""
        if not isinstance(driver, MpcDriver):
            raise TypeError(f"add_driver takes a lanechange_mpc.MpcDriver (built-in drivers need no adding), got {type(driver).__name__}")
        same_name = next((d for d in self._drivers if d.name == driver.name), None)
        if same_name is not None:
            if not same_name.stands_for(driver):
                raise _core.ConfigError(
                    f"invalid driver: another driver named {driver.name!r} is registered ({same_name!r}); give this one "
                    f"another `name`, or ask the registered one by its name"
                )
            return
        self._open_core().register_driver(driver.spec())
        self._drivers.append(driver)

    def _specs(self, drivers: list[Any]) -> list[Any]:
        """The Rust core's driver specs of ``drivers`` (a batch's: one list per sub-environment, or none)."""
        if not self._batch:
            return [d.spec() for d in drivers]
        return [[d.spec() for d in env_drivers] for env_drivers in drivers] if drivers[0] else []

    def _restore_core(self, core_state: str | bytes, drivers: list[Any]) -> Any:
        core_type = _core.BatchEnv if self._batch else _core.AgentEnv
        return core_type.from_state(core_state, self._timing_info, self._specs(drivers))

    def _copy_core(self) -> Any:
        """The core's state for a copy, at the cost of the state's size: the Rust core itself copied, or,
        when drivers with Python predictors are registered, its full-state snapshot (restored on a copy of
        those predictors, so a copy never shares a predictor object with the original)."""
        core = self._open_core()
        return core.get_state_bytes() if self._specs(self._drivers) else core.copy()

    def _core_from(self, core: Any, drivers: list[Any]) -> Any:
        """A core in the snapshot's state with this environment's own settings (``timing_info``)."""
        return self._restore_core(core, drivers) if isinstance(core, (str, bytes)) else core.copy(self._timing_info)

    def get_state(self) -> dict[str, Any]:
        """A snapshot (picklable when the drivers' predictors are); :meth:`set_state` on an environment of
        the same kind restores it, including the step count that truncates the episode."""
        # The drivers first: pickling them explains an unpicklable predictor before the core is reached.
        state = {"version": STATE_VERSION, "form": self._FORM, "drivers": copy.deepcopy(self._drivers), "core": self._copy_core()}
        for name in self._EPISODE_ATTRIBUTES:
            state[name] = _copy_value(getattr(self, name, None), {})
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Puts this environment in the state of :meth:`get_state`'s snapshot, which must come from an
        environment of the same config (a ``ConfigError`` names the first field that differs)."""
        if not isinstance(state, dict) or state.get("version") != STATE_VERSION:
            found = f"version {state.get('version')!r}" if isinstance(state, dict) else f"a {type(state).__name__}"
            raise _core.ConfigError(f"invalid environment state: expected a get_state() snapshot of version {STATE_VERSION}, got {found}")
        lacking = [key for key in ("form", "core", "drivers") if key not in state]
        if lacking:
            raise _core.ConfigError(f"invalid environment state: the snapshot lacks {lacking}")
        if state["form"] != self._FORM:
            raise _core.ConfigError(f"invalid environment state: it is the snapshot of a {state['form']}, this is a {self._FORM}")
        expected = _core.BatchEnv if self._batch else _core.AgentEnv
        if not isinstance(state["core"], (str, bytes, expected)):
            raise _core.ConfigError(
                f"invalid environment state: its core is a {type(state['core']).__name__}, this environment needs a {expected.__name__}"
            )
        missing = [name for name in self._EPISODE_ATTRIBUTES if name not in state]
        if missing:
            raise _core.ConfigError(f"invalid environment state: the snapshot lacks {missing}")
        self._check_drivers(state["drivers"])
        drivers = copy.deepcopy(state["drivers"])
        core = self._core_from(state["core"], drivers)
        # The spaces, agent names and episode length of this environment were set up for its own config.
        differs = self._open_core().config_difference(core)
        if differs is not None:
            raise _core.ConfigError(
                f"invalid environment state: it was taken from an environment configured otherwise (`{differs}` differs); "
                "restore it into an environment made with the same options"
            )
        self._check_episode_attributes(state, len(drivers))
        self._core = core
        self._drivers = drivers
        for name in self._EPISODE_ATTRIBUTES:
            setattr(self, name, _copy_value(state[name], {}))

    def _check_episode_attributes(self, state: dict[str, Any], driver_lists: int) -> None:
        """Refuses a snapshot (of this environment's config) whose Python attributes, or a batch's count of
        driver lists (``driver_lists``), this environment could not run with: a hand-edited one, which
        would fail later, at a reset or a copy, with an unrelated error."""
        for name, types in self._EPISODE_ATTRIBUTES.items():
            value = state[name]
            if not isinstance(value, types):
                _refuse_state(name, value, " or ".join("None" if t is type(None) else t.__name__ for t in types))
        if self._batch:
            # One generator position and one driver list per sub-environment.
            generators = state.get("_episode_generators")
            if isinstance(generators, np.ndarray) and generators.shape != self._episode_generators.shape:
                _refuse_state("_episode_generators.shape", generators.shape, str(self._episode_generators.shape))
            if driver_lists != len(self._drivers):
                _refuse_state("drivers", f"{driver_lists} lists", f"{len(self._drivers)}, one per sub-environment")

    def _check_drivers(self, drivers: Any) -> None:
        """Refuses a snapshot's drivers unless they are :class:`MpcDriver` values, a list per
        sub-environment for a batch (their count is checked once the snapshot's config is known to be
        this environment's: :meth:`_check_episode_attributes`)."""
        if self._batch:
            if not (isinstance(drivers, list) and drivers and all(isinstance(d, list) for d in drivers)):
                _refuse_state("drivers", drivers, "a list of lists of lanechange_mpc.MpcDriver (one per sub-environment)")
            flat = [d for env_drivers in drivers for d in env_drivers]
        else:
            if not isinstance(drivers, list):
                _refuse_state("drivers", drivers, "a list of lanechange_mpc.MpcDriver")
            flat = drivers
        if not all(isinstance(d, MpcDriver) for d in flat):
            _refuse_state("drivers", drivers, "lanechange_mpc.MpcDriver values")

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        """A copy at the cost of the state's size: the Rust core copied, the attributes that change while
        the environment runs (``_EPISODE_ATTRIBUTES``, the drivers) deep-copied, the spaces copied with
        their own random generators (sampling the copy's leaves the original's as it was), and what is
        fixed at construction (spec, names, render settings, the spaces' bounds) shared."""
        twin = type(self).__new__(type(self))
        memo[id(self)] = twin
        twin.__dict__.update(self.__dict__)
        for key in self._TRANSIENT_ATTRIBUTES:
            if key in twin.__dict__:
                twin.__dict__[key] = None
        for key, value in self.__dict__.items():
            if isinstance(value, Space):
                twin.__dict__[key] = _independent_space(value, memo)
        for key in (*self._EPISODE_ATTRIBUTES, "_drivers"):
            if key in self.__dict__:
                twin.__dict__[key] = _copy_value(self.__dict__[key], memo)
        if self._core is not None:
            core = self._copy_core()
            twin._core = twin._restore_core(core, twin._drivers) if isinstance(core, bytes) else core
        return twin

    def __getstate__(self) -> dict[str, Any]:
        """Pickled as the Rust core's binary snapshot, display handles dropped, NumPy generators as their
        bit generators' states and ``Box`` / ``Discrete`` spaces as their definitions."""
        state = dict(self.__dict__)
        state["_core"] = None if self._core is None else self._core.get_state_bytes()
        for name in self._TRANSIENT_ATTRIBUTES:
            if name in state:
                state[name] = None
        for name, value in state.items():
            if isinstance(value, np.random.Generator):
                state[name] = _GeneratorState.of(value)
            elif type(value) in (Box, Discrete):
                state[name] = _SpaceState.of(value)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        core = state.pop("_core")
        for name, value in state.items():
            if isinstance(value, (_GeneratorState, _SpaceState)):
                state[name] = value.restored()
        self.__dict__.update(state)
        self._core = None if core is None else self._restore_core(core, self._drivers)


def _refuse_state(what: str, found: Any, expected: str) -> NoReturn:
    raise _core.ConfigError(f"invalid environment state: `{what}` is {found!r:.60}, expected {expected}")


def _independent_space(space: Space, memo: dict[int, Any]) -> Space:
    """``space`` with a random generator of its own in the same state, once per copy (``memo``: a wrapper
    holding the same space gets the same copy). The common flat spaces share their bounds (never
    written) with ``space``; others are deep-copied."""
    if id(space) in memo:
        return memo[id(space)]
    if type(space) not in (Box, Discrete, MultiDiscrete):
        return copy.deepcopy(space, memo)
    twin = object.__new__(type(space))
    twin.__dict__.update(space.__dict__)
    rng = space._np_random
    twin._np_random = None if rng is None else _GeneratorState.of(rng).restored()
    memo[id(space)] = twin
    return twin


def _driven_driver_name(options: Any, agents: list[str]) -> str | None:
    """The name of the :class:`MpcDriver` of the one vehicle no agent drives, if there is such a driver."""
    if len(agents) != 1:
        return None
    driver = options.tv_driver if agents[0] == "ev" else options.ev_driver
    return None if isinstance(driver, str) else driver.name


def per_environment(drivers: list[Any], num_envs: int) -> list[list[Any]]:
    """``num_envs`` driver lists for a batch's sub-environments: the first ``drivers`` themselves, each
    other a deep copy (:meth:`lanechange_mpc.MpcDriver.__deepcopy__`: a ``shared`` predictor stays one
    object), so that a predictor keeping state between calls keeps it per sub-environment."""
    return [drivers] + [copy.deepcopy(drivers) for _ in range(num_envs - 1)]


def _pair(action: Any, what: str) -> tuple[float, float]:
    """One continuous action as ``(a, delta)``. The common case, a float array of shape ``(2,)``, is
    passed on as is (the Rust core rejects NaN and infinity, naming the vehicle); anything else is checked
    and converted by :func:`action_array`."""
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
        a, delta = action.tolist()
        return a, delta
    checked = action_array(action, (2,), what)
    return float(checked[0]), float(checked[1])


_PLACEHOLDER_SEED = np.random.SeedSequence(0)


class _GeneratorState(NamedTuple):
    """A NumPy generator as its bit generator's class and state: what a copy or a pickle needs of it, at a
    fraction of the cost of the generator's own pickling."""

    bit_generator: type
    state: dict[str, Any]

    @staticmethod
    def of(generator: np.random.Generator) -> _GeneratorState:
        return _GeneratorState(type(generator.bit_generator), generator.bit_generator.state)

    def restored(self) -> np.random.Generator:
        # Seeded from a ready seed sequence (hashing a fresh seed costs more), then overwritten.
        bit_generator = self.bit_generator(_PLACEHOLDER_SEED)
        bit_generator.state = self.state
        return np.random.Generator(bit_generator)


#: Spaces rebuilt by unpickling, by their definition: a later unpickling copies one instead of running
#: Gymnasium's checks again (a space's own pickling costs more than the Rust core's snapshot).
_SPACES: dict[tuple[Any, ...], Box | Discrete] = {}
_SPACES_KEPT = 16


class _SpaceState(NamedTuple):
    """A ``Box`` or ``Discrete`` space as its definition (bounds as bytes) and its random generator."""

    definition: tuple[Any, ...]
    generator: _GeneratorState | None

    @staticmethod
    def of(space: Box | Discrete) -> _SpaceState:
        if isinstance(space, Box):
            definition: tuple[Any, ...] = ("box", space.shape, space.dtype.str, space.low.tobytes(), space.high.tobytes())
        else:
            definition = ("discrete", int(space.n), int(space.start), space.dtype.str)
        rng = space._np_random
        return _SpaceState(definition, None if rng is None else _GeneratorState.of(rng))

    def restored(self) -> Box | Discrete:
        template = _SPACES.get(self.definition)
        if template is None:
            template = _space_from(self.definition)
            if len(_SPACES) >= _SPACES_KEPT:
                _SPACES.pop(next(iter(_SPACES)))
            _SPACES[self.definition] = template
        # A shallow copy (without copy.copy's reduce protocol): the bounds are shared (never written),
        # the generator is the pickled one's.
        space = object.__new__(type(template))
        space.__dict__.update(template.__dict__)
        space._np_random = None if self.generator is None else self.generator.restored()
        return space


def _space_from(definition: tuple[Any, ...]) -> Box | Discrete:
    if definition[0] == "box":
        _, shape, dtype, low, high = definition
        bounds = [np.frombuffer(b, dtype=dtype).reshape(shape) for b in (low, high)]
        return Box(low=bounds[0], high=bounds[1], shape=shape, dtype=np.dtype(dtype))
    _, n, start, dtype = definition
    return Discrete(n, start=start, dtype=np.dtype(dtype))


def _copy_value(value: Any, memo: dict[int, Any]) -> Any:
    """``copy.deepcopy``, with a faster path for NumPy generators (their pickling deep copy is slow)."""
    if isinstance(value, np.random.Generator):
        return _GeneratorState.of(value).restored()
    return copy.deepcopy(value, memo)


#: Words of a PCG64 generator's position (Gymnasium's ``seeding.np_random`` makes PCG64 generators): a
#: flag that there is one, its 128-bit state and increment as high and low words, its buffered 32 bits.
_PCG64_WORDS = 7
_LOW_64 = (1 << 64) - 1


def _pcg64_position(generator: np.random.Generator) -> list[int]:
    state = generator.bit_generator.state
    s, inc = state["state"]["state"], state["state"]["inc"]
    return [1, s >> 64, s & _LOW_64, inc >> 64, inc & _LOW_64, state["has_uint32"], state["uinteger"]]


def _pcg64_at(position: np.ndarray) -> np.random.Generator:
    _, s_high, s_low, inc_high, inc_low, has_uint32, uinteger = (int(w) for w in position)
    bit_generator = np.random.PCG64(_PLACEHOLDER_SEED)
    bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (s_high << 64) | s_low, "inc": (inc_high << 64) | inc_low},
        "has_uint32": has_uint32,
        "uinteger": uinteger,
    }
    return np.random.Generator(bit_generator)
