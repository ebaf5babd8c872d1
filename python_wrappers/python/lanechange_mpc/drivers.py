"""MPC drivers on your own predictor: :class:`MpcDriver` goes wherever a built-in driver name goes.

``gymnasium.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(mine, preset="defensive"))``
drives the EV with the paper's MPC whose safety constraint avoids the TV as ``mine`` predicts it;
:class:`lanechange_mpc.policies.MpcPolicy` and :func:`lanechange_mpc.evaluate.evaluate_drivers` take one
too. Inside Rust the predictor is one more ``TrajectoryPredictor``: the MPC, the onset hedge, the
warm starts and the metrics are those of the built-in ``gru_mpc`` and ``cv_mpc``.
"""

from __future__ import annotations

import copy
import pickle
import warnings
import weakref
from collections.abc import Callable
from typing import Any

from lanechange_mpc._config import config_json
from lanechange_mpc._core import ConfigError, ConstantVelocity, EpisodeStateError, Gru, Mpc, driver_names, mpc_presets
from lanechange_mpc.predictors import predictor_name


def mpc_driver_name(base: str) -> str:
    """The name of the MPC driver on the predictor called ``base``: ``<base>_mpc``, or ``user_<base>_mpc``
    where that is a built-in driver's (a predictor called ``cv`` does not take ``cv_mpc``'s place)."""
    return f"{base}_mpc" if f"{base}_mpc" not in driver_names() else f"user_{base}_mpc"


class MpcDriver:
    """The paper's MPC with the safety constraint on ``predictor``'s prediction of the other vehicle.

    :param predictor: any object with ``predict(request) -> array (steps, 2)`` (the
        :class:`lanechange_mpc.predictors.Predictor` protocol).
    :param preset: an MPC preset (one of :func:`lanechange_mpc.mpc_presets`); default: the MPC config
        of the vehicle it drives (``sim_config["ev_mpc"]`` or ``["tv_mpc"]``).
    :param mpc: MPC config fields instead of a preset (as ``sim_config["ev_mpc"]``); errors name the field.
    :param name: the driver's name in infos and results (default ``"<predictor name>_mpc"``, or
        ``"reactive_<predictor name>_mpc"``).
    :param reactive: the reactive driver (``reactive_mpc``, docs/interaction.md) on this predictor: it
        re-decides its lane change from the other vehicle's state every step (``sim_config["reactive"]``)
        and its MPC (default ``sim_config["reactive"]["mpc"]``) avoids the other vehicle as ``predictor``
        predicts it.
    """

    def __init__(
        self, predictor: Any, *, preset: str | None = None, mpc: dict[str, Any] | None = None, name: str | None = None, reactive: bool = False
    ) -> None:
        if isinstance(predictor, type):
            raise TypeError(
                f"`predictor` must be a predictor object, got the class {predictor.__name__}: pass an instance, {predictor.__name__}(...)"
            )
        if not callable(getattr(predictor, "predict", None)):
            raise TypeError(f"`predictor` needs a method predict(request) -> array (steps, 2); {type(predictor).__name__} has none")
        if preset is not None and mpc is not None:
            raise TypeError("give `preset` or `mpc`, not both")
        if preset is not None and preset not in mpc_presets():
            raise ConfigError(f"invalid argument `preset`: {preset!r}; expected one of {mpc_presets()}")
        if mpc is not None and not isinstance(mpc, dict):
            raise TypeError(f"`mpc` must be a dict of MPC config fields, got {type(mpc).__name__}")
        if mpc is not None:
            Mpc(mpc)  # a bad field is refused here, named, rather than when an environment builds the driver
        if not isinstance(reactive, bool):
            raise TypeError(f"`reactive` must be a bool, got {type(reactive).__name__}")
        self.predictor = predictor
        self.mpc: str | dict[str, Any] | None = preset if preset is not None else mpc
        self.reactive = reactive
        if name is None:
            name = mpc_driver_name(("reactive_" if reactive else "") + predictor_name(predictor))
        if not isinstance(name, str):
            raise TypeError(f"`name` must be a str, got {type(name).__name__}")
        self.name = name

    def spec(self) -> tuple[str, Any, str | None, bool]:
        """``(name, predictor, mpc config JSON or None, reactive)``, as the Rust core takes it."""
        return self.name, self.predictor, None if self.mpc is None else config_json(self.mpc, "mpc"), self.reactive

    def __repr__(self) -> str:
        return f"MpcDriver({self.predictor!r}, mpc={self.mpc!r}, name={self.name!r}, reactive={self.reactive!r})"

    def copies(self, predictor: Any) -> bool:
        """Whether this driver calls ``predictor`` itself or a copy made of it (a copied or restored
        environment's drivers call copies of the objects given): how an environment tells a driver it
        already has from another one of the same name."""
        origin = self.__dict__.get("_copied_from")
        return predictor is self.predictor or (origin is not None and predictor is origin())

    def stands_for(self, other: MpcDriver) -> bool:
        """Whether ``other`` (a driver of this one's name) is this driver: the same MPC config and kind, on
        its predictor object or one this driver's predictor is a copy of."""
        return self.copies(other.predictor) and (self.mpc, self.reactive) == (other.mpc, other.reactive)

    def __deepcopy__(self, memo: dict[int, Any]) -> MpcDriver:
        # A copied environment continues with a copy of the predictor, so a stateful predictor's copy
        # continues bit for bit too (see `copy_predictor`). The copy remembers the object it descends
        # from (the caller's own, not copied) for `copies`, weakly where the object allows it, so that a
        # copy does not keep a model alive that its caller has dropped.
        twin = MpcDriver.__new__(MpcDriver)
        memo[id(self)] = twin
        predictor = copy_predictor(self.predictor, self.name, memo)
        twin.__dict__.update({key: copy.deepcopy(value, memo) for key, value in self.__dict__.items() if key not in ("predictor", "_copied_from")})
        twin.predictor = predictor
        twin._copied_from = self.__dict__.get("_copied_from") or _reference(self.predictor)
        return twin

    def __getstate__(self) -> dict[str, Any]:
        _or_type_error(
            lambda: pickle.dumps(self.predictor),
            f"cannot pickle driver {self.name!r}: its predictor {self.predictor!r} cannot be pickled",
            "Define the predictor's class at module level with picklable state, or copy the environment with copy.deepcopy instead.",
        )
        # An unpickled driver descends from no object of the process that reads it.
        return {key: value for key, value in self.__dict__.items() if key != "_copied_from"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.__dict__.setdefault("reactive", False)  # a driver pickled without the field is not reactive


def _reference(value: Any) -> Callable[[], Any]:
    """A call that returns ``value`` while it lives: a weak reference, or a strong one for objects that
    take no weak references."""
    try:
        return weakref.ref(value)
    except TypeError:
        return lambda: value


def copy_predictor(predictor: Any, driver: str, memo: dict[int, Any] | None = None) -> Any:
    """The object a copy of driver ``driver`` (an environment's copy, another sub-environment, an
    evaluation episode) calls: a deep copy of ``predictor``, or ``predictor`` itself when it declares
    ``shared = True`` (its ``predict`` keeps no state between calls). One that cannot be deep-copied is a
    ``TypeError`` naming the driver and both ways out."""
    if getattr(predictor, "shared", False):
        return predictor
    return _or_type_error(
        lambda: copy.deepcopy(predictor, memo),
        f"cannot copy driver {driver!r}: its predictor {predictor!r} cannot be deep-copied",
        "Give its class a __deepcopy__, or set `shared = True` on it if its predict keeps no state between calls "
        "(every copy then calls the one object).",
    )


def answers_in_batches(predictor: Any) -> bool:
    """Whether ``predictor`` is asked once per step for all the sub-environments of a vector environment
    (or the episodes of an evaluation): it is ``shared`` (one object serves them all), has
    ``predict_batch`` and needs no true future."""
    return (
        bool(getattr(predictor, "shared", False))
        and callable(getattr(predictor, "predict_batch", None))
        and not getattr(predictor, "needs_true_future", False)
    )


def warn_if_batches_go_unused(driver: MpcDriver, stacklevel: int) -> None:
    """Warns when ``driver``'s predictor has a ``predict_batch`` that will not be asked (it is not
    ``shared``, or needs the true future); the built-in predictors' ``predict_batch`` is for offline use."""
    predictor = driver.predictor
    if isinstance(predictor, (Gru, ConstantVelocity)) or answers_in_batches(predictor) or not callable(getattr(predictor, "predict_batch", None)):
        return
    warnings.warn(
        f"driver {driver.name!r}: its predictor has predict_batch but is not `shared = True` (or needs the true future), so "
        "it is asked request by request, each sub-environment or episode on its own copy; declare it shared if predict "
        "keeps no state between calls",
        stacklevel=stacklevel + 1,
    )


def _or_type_error(attempt: Callable[[], Any], failure: str, advice: str) -> Any:
    """``attempt()``; any exception it raises becomes a ``TypeError`` saying ``failure``, why and ``advice``
    (pickling or copying a user's predictor can fail in any way), but for an ``EpisodeStateError``: an
    environment the predictor holds is in use by the very call that copies it, which is that call's
    fault, not the predictor's."""
    try:
        return attempt()
    except EpisodeStateError:
        raise
    except Exception as e:  # noqa: BLE001 - any failure is reported the same way
        raise TypeError(f"{failure} ({e}). {advice}") from e


def as_driver(value: Any, what: str) -> str | MpcDriver:
    """A driver keyword's value: a built-in driver name or an :class:`MpcDriver`."""
    if isinstance(value, (str, MpcDriver)):
        return value
    if callable(getattr(value, "predict", None)):
        raise TypeError(f"argument `{what}` got a predictor; wrap it as lanechange_mpc.MpcDriver(predictor)")
    raise TypeError(f"argument `{what}` must be a driver name (one of {driver_names()}) or a lanechange_mpc.MpcDriver, got {type(value).__name__}")
