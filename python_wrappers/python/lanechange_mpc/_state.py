"""State copies for every environment form: ``get_state()`` / ``set_state()``, pickling and
``copy.deepcopy``. The Rust core is captured as a replayable record (config, scenario, random-generator
position and the calls since the last reset), so a copy continues bit for bit like the original."""

from __future__ import annotations

import copy
from typing import Any


class RustStateMixin:
    """For forms whose Rust core is ``self._core`` (``_core.AgentEnv`` or ``_core.BatchEnv``).

    Subclasses set ``_CORE_TYPE`` (the core class, which provides ``get_state``/``from_state``) and
    ``_EPISODE_ATTRIBUTES`` (the Python attributes that change while the environment runs, e.g. its
    ``np_random``), and keep the core's ``timing`` flag in ``self._timing_info``.
    """

    _CORE_TYPE: Any
    _EPISODE_ATTRIBUTES: tuple[str, ...] = ()
    #: Attributes never copied (display handles); a copy recreates them on demand.
    _TRANSIENT_ATTRIBUTES: tuple[str, ...] = ("_figure", "_image")

    def _open_core(self) -> Any:
        """The Rust core; after ``close()`` an ``EpisodeStateError``."""
        if self._core is None:
            from lanechange_mpc._core import EpisodeStateError

            raise EpisodeStateError("the environment is closed")
        return self._core

    def get_state(self) -> dict[str, Any]:
        """A picklable snapshot; :meth:`set_state` on an environment of the same kind restores it."""
        state = {"core": self._open_core().get_state()}
        for name in self._EPISODE_ATTRIBUTES:
            state[name] = copy.deepcopy(getattr(self, name, None))
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Puts this environment in the state of :meth:`get_state`'s snapshot (its config included)."""
        self._core = self._CORE_TYPE.from_state(state["core"], self._timing_info)
        for name in self._EPISODE_ATTRIBUTES:
            setattr(self, name, copy.deepcopy(state[name]))

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_core"] = None if self._core is None else self._core.get_state()
        for name in self._TRANSIENT_ATTRIBUTES:
            if name in state:
                state[name] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        core = state.pop("_core")
        self.__dict__.update(state)
        self._core = None if core is None else self._CORE_TYPE.from_state(core, self._timing_info)
