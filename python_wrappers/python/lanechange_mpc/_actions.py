"""Conversion of user actions to float arrays, shared by every environment form: anything that is not a
finite number array of the right shape raises ``InvalidActionError`` (a ``ValueError``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lanechange_mpc._core import InvalidActionError


def action_array(value: Any, shape: tuple[int, ...], what: str = "action") -> np.ndarray:
    """``value`` as a float64 array of ``shape``; raises ``InvalidActionError`` naming ``what`` otherwise."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidActionError(f"{what} must be numbers, got {value!r}") from e
    if a.shape != shape:
        raise InvalidActionError(f"{what} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidActionError(f"{what} must be finite, got {a.tolist()}")
    return a
