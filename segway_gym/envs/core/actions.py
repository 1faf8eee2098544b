"""Actions at the edge: one rule for both envs, refusing what is not a finite number before anything changes.

Strings (``"0.5"``), booleans and objects are refused, not converted: numpy
would turn ``"0.5"`` into 0.5 and ``True`` into 1.0 without a word.
"""

from __future__ import annotations

import math

import numpy as np

_NUMERIC_KINDS = "fiu"  # float, signed and unsigned int: not bool ("b"), str ("U"), object ("O")


def _as_numbers(action, name: str, shape: str) -> np.ndarray:
    if isinstance(action, (str, bytes)):
        raise ValueError(f"{name} must be numbers of shape {shape}, got the string {action!r}")
    try:
        array = np.asarray(action)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be numbers of shape {shape}, got {action!r}") from error
    if array.dtype.kind not in _NUMERIC_KINDS:
        raise ValueError(f"{name} must be numbers of shape {shape}, got {array.dtype} values: {action!r}")
    return array.astype(np.float64, copy=False)


def validate_single(action) -> float:
    """The single action value as a float, clipped to [-1, 1]; ValueError if it is not one finite number."""
    # Fast path for what SB3 and most users send: a float array of shape (1,).
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.char in "fd":
        value = action.item()  # a Python float, without the numpy scalar that action[0] builds
    elif type(action) is float:
        value = action
    else:
        array = _as_numbers(action, "action", "(1,)")
        if array.size != 1 or array.ndim > 1:
            raise ValueError(f"action must have shape (1,), got shape {array.shape}")
        value = float(array.reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"action must be finite, got {action!r}")
    return -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)


def validate_vector(action, size: int) -> tuple[float, ...]:
    """An action of ``size`` motors as floats, each clipped to [-1, 1]; ValueError if it is not ``size`` finite
    numbers (the rule of :func:`validate_single`, one value per motor)."""
    if type(action) is np.ndarray and action.shape == (size,) and action.dtype.char in "fd":
        values = action.tolist()  # Python floats, without the numpy scalars that indexing builds
    else:
        array = _as_numbers(action, "action", f"({size},)")
        if array.shape != (size,):
            raise ValueError(f"action must have shape ({size},), got shape {array.shape}")
        values = array.tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"action must be finite, got {action!r}")
    if -1.0 <= min(values) and max(values) <= 1.0:  # the common case, already in range: no clipping to do
        return tuple(values)
    return tuple(-1.0 if value < -1.0 else (1.0 if value > 1.0 else value) for value in values)


def validate_batch(actions, num_envs: int, size: int = 1) -> np.ndarray:
    """A batch of actions as a fresh float64 array clipped to [-1, 1]: (num_envs,) for one motor (``size`` 1),
    (num_envs, size) otherwise; ValueError if it is not that."""
    if type(actions) is not np.ndarray or actions.dtype.kind not in _NUMERIC_KINDS:
        actions = _as_numbers(actions, "actions", f"({num_envs}, {size})")
    allowed = ((num_envs, 1), (num_envs,)) if size == 1 else ((num_envs, size),)
    if actions.shape not in allowed:
        shapes = f"({num_envs}, 1) or ({num_envs},)" if size == 1 else f"({num_envs}, {size})"
        raise ValueError(f"actions must have shape {shapes}, got {actions.shape}")
    a = actions.astype(np.float64).reshape((num_envs,) if size == 1 else (num_envs, size))  # a copy: clipped below
    # The least and the greatest value: NaN in either if any is NaN, ±inf if any is infinite (a sum would be one
    # pass too, but it overflows for valid actions near 1e308); two reductions, no temporary array.
    low, high = a.min(), a.max()
    if not (math.isfinite(low) and math.isfinite(high)):
        bad = np.flatnonzero(~np.isfinite(a).reshape(num_envs, -1).all(axis=1))
        raise ValueError(f"actions must be finite; envs {bad[:10].tolist()} got NaN or inf")
    if low < -1.0:
        np.maximum(a, -1.0, out=a)  # in place: half the cost of np.clip on a batch
    if high > 1.0:
        np.minimum(a, 1.0, out=a)
    return a
