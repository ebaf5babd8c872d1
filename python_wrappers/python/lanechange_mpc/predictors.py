"""Trajectory predictors for the MPC's safety constraint: the built-in ones and the protocol yours follows.

A predictor is any object with ``predict(request) -> array (steps, 2)``: the TV's predicted ``[x, y]``
(metres) at ``request.step_dt_s, 2 * request.step_dt_s, ...`` ahead, one row per step. The request
(:class:`PredictionRequest`) carries the TV's observed history (``(M, 2)``, ``history_dt_s`` apart,
oldest first, the last row current), its heading and speed, how many steps are wanted and how far apart,
the road's lanes, and the requesting vehicle's own state and history (for interaction-aware
predictors). Optional attributes: ``name`` (a str for results; default the class name),
``needs_true_future = True`` (oracle-style: ``request.true_future`` is then filled in), ``shared`` and a
method ``reset()``, called when an episode starts (see :class:`Predictor`). The MPC drivers
call ``predict`` once per vehicle and control step; the built-in predictors also have
``predict_batch(requests) -> array (B, steps, 2)`` for offline use.

Built in: :class:`Gru` (the paper's network, pure-Rust inference; ``Gru.shipped()`` is ``gru_mpc``'s) and
:class:`ConstantVelocity` (``cv_mpc``'s).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from lanechange_mpc._core import ConstantVelocity, Gru, PredictionRequest

__all__ = ["ConstantVelocity", "Gru", "PredictionRequest", "Predictor", "predictor_name"]


@runtime_checkable
class Predictor(Protocol):
    """What the MPC drivers call: the TV's positions at the requested steps, shape ``(request.steps, 2)``.

    Optional attributes: ``name`` (what results call it), ``needs_true_future`` (an oracle: the request
    carries the TV's true future) and ``shared``. Each environment drives with its own object, so state a
    predictor keeps between calls never mixes environments: the single environment calls the object
    given; each further sub-environment of a vector environment a deep copy of it, made when the vector
    environment is built; each episode of an evaluation a fresh deep copy (the object given is not called
    there, and episodes run on worker threads); copies and restored states of an environment the
    snapshot's copy. ``shared = True`` declares that ``predict`` keeps no state between calls: one object
    then serves all of them and is never copied (a large model, or one that cannot be deep-copied).

    A method ``reset()`` (optional) forgets what earlier episodes taught the predictor: each environment
    calls it on its object when an episode starts (``reset``, a vector environment's autoreset, each
    evaluation episode), before the episode's first ``predict``; restoring a state is no new episode and
    does not call it. An exception in it is a :class:`lanechange_mpc.DriverError` from the environment's
    ``reset``.

    A ``shared`` predictor with ``predict_batch(requests) -> array (len(requests), steps, 2)`` is asked
    once per step by a vector environment for all its sub-environments, and once per control period by an
    evaluation for the episodes under way (rows in their order, each what ``predict`` would answer).
    """

    def predict(self, request: PredictionRequest) -> np.ndarray: ...


def predictor_name(predictor: Any) -> str:
    """What results call ``predictor``: its ``name`` attribute, or its class name if it has none (or
    ``None``); a ``name`` that is not a non-empty str is a ``TypeError``, since it would name results."""
    name = getattr(predictor, "name", None)
    if name is None:
        return type(predictor).__name__
    if not isinstance(name, str) or not name:
        raise TypeError(f"the predictor's `name` must be a non-empty str, got {type(name).__name__} {name!r}")
    return name
