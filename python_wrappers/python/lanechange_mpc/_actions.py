"""Action spaces and the conversion of user actions, shared by every environment form: continuous actions
are ``Box(-1, 1, (2,))``, meta-actions ``Discrete(5)`` (names in ``META_ACTIONS``); anything else raises
``InvalidActionError`` (a ``ValueError``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from lanechange_mpc._core import InvalidActionError, meta_action_names

#: The meta-actions (``action="meta"``) in index order; action 0 keeps lane and speed.
META_ACTIONS: tuple[str, ...] = tuple(meta_action_names())


def single_action_space(action: str) -> spaces.Space:
    """One vehicle's action space for ``action="continuous"`` or ``"meta"``."""
    if action == "meta":
        return spaces.Discrete(len(META_ACTIONS))
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def meta_indices(value: Any, count: int, what: str = "meta-action") -> list[int]:
    """``count`` meta-action indices from ``value`` (an int, or an array of ``count`` ints)."""
    a = np.asarray(value)
    if a.dtype.kind not in "iu" and not (a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a))):
        raise InvalidActionError(f"{what} must be integers from 0 to {len(META_ACTIONS) - 1}, got {value!r}")
    flat = a.reshape(-1).astype(np.int64)
    if flat.size != count or np.any(flat < 0) or np.any(flat >= len(META_ACTIONS)):
        raise InvalidActionError(f"{what} must be {count} integer(s) from 0 to {len(META_ACTIONS) - 1} {META_ACTIONS}, got {value!r}")
    return [int(x) for x in flat]


def action_array(value: Any, shape: tuple[int, ...], what: str = "action") -> np.ndarray:
    """``value`` as a float64 array of ``shape``; raises ``InvalidActionError`` naming ``what`` otherwise."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as e:
        raise InvalidActionError(f"{what} must be numbers, got {value!r}") from e
    # Not bools, complex numbers (numpy would drop the imaginary part) or strings; objects (Decimal,
    # Fraction, ints beyond int64) if they convert to float.
    if a.dtype.kind not in "iufO":
        raise InvalidActionError(f"{what} must be real numbers, got {value!r} (dtype {a.dtype})")
    try:
        a = a.astype(np.float64, copy=False)
    except (TypeError, ValueError, OverflowError) as e:  # OverflowError: an int beyond any float
        raise InvalidActionError(f"{what} must be real numbers, got {value!r}") from e
    if a.shape != shape:
        raise InvalidActionError(f"{what} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidActionError(f"{what} must be finite, got {a.tolist()}")
    return a
