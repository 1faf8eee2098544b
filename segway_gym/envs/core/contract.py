"""The Gymnasium contract as every family's env and batch keep it: the episode's length, the observation's
bound, the reset options and masks, the render modes, what an ended episode's reading of a diverged state
becomes, and the one warning of a diverged simulation."""

from __future__ import annotations

import numpy as np
from gymnasium import logger

MAX_EPISODE_STEPS = 1000
"""Steps per episode of the registered envs (10 s at the default dt); gym.make's TimeLimit."""

MAX_START_RATE = 100.0
"""m/s and rad/s: the largest ``|x_dot|`` and ``|phi_dot|`` a start state may have (far beyond any Segway)."""

OBSERVATION_BOUND = float(np.finfo(np.float32).max)
"""The bound of every state component of the observation: the largest float32 stands in for infinity,
as in CartPole, so that any state the physics reaches, noisy or not, lies inside the space."""

PARAMS_INFO = "params"
"""The reset info key of each episode's machine when machine randomisation
(:class:`~segway_gym.sim.disturbances.MachineRandomization`) is on."""


def warn_diverged() -> None:
    """Both envs' one warning (once per env) for a state that overflowed: the episode ends there."""
    logger.warn("the simulation diverged (a non-finite state): the episode ends; a smaller dt or more substeps, "
                "or a less extreme machine, may help")


def on_floats(function, args: tuple, fast: tuple, slow: tuple):
    """``function(*args, *fast)``: a single env's step function on Python floats, with ``math``'s strategies
    ``fast``; where a diverged state overflows float arithmetic (``math.sin(inf)`` raises), the same function on
    numpy scalars with numpy's strategies ``slow``, its warnings silenced, as the batch computes it, and its
    numbers back as floats (in the tuples it returns)."""
    try:
        return function(*args, *fast)
    except (ValueError, OverflowError):
        with np.errstate(all="ignore"):
            return _as_floats(function(*(_as_numpy(a) for a in args), *slow))


def _as_numpy(value):
    if isinstance(value, float):
        return np.float64(value)
    if type(value) is tuple and value and all(isinstance(v, float) for v in value):  # a state, not a machine
        return tuple(np.float64(v) for v in value)
    return value


def _as_floats(value):
    if isinstance(value, tuple):
        return tuple(_as_floats(v) for v in value)
    return float(value) if isinstance(value, (float, np.floating)) or (
        isinstance(value, np.ndarray) and value.ndim == 0) else value


def check_options(options, known: tuple[str, ...]) -> dict:
    """``reset``'s ``options``: None or a dict of the ``known`` keys only (an unknown one is a ValueError naming
    it, where it would otherwise be ignored)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {options!r}")
    unknown = sorted(set(options) - set(known), key=str)
    if unknown:
        raise ValueError(f"options: unknown key(s) {', '.join(map(repr, unknown))}; this env takes "
                         f"{', '.join(map(repr, known))}")
    return options


def batch_reset_mask(options: dict, num_envs: int, started: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """A batch's ``reset(options=)`` ``reset_mask``: ``(mask, partial)``, the envs to reset (all without one) and
    the given mask itself (None without one); ValueError for a mask that is not bool (num_envs,), ResetNeeded
    for one before the first reset (``started`` False)."""
    from gymnasium.error import ResetNeeded

    mask = options.get("reset_mask")
    if mask is None:
        return np.ones(num_envs, dtype=bool), None
    mask = np.asarray(mask)
    if mask.shape != (num_envs,) or mask.dtype != bool:
        raise ValueError(f"options['reset_mask'] must be a bool array of shape ({num_envs},)")
    if not started:
        raise ResetNeeded("Call reset() without a reset_mask first.")
    return mask, mask


def check_render_mode(render_mode, render_modes) -> None:
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {render_modes} or None, got {render_mode!r}")


def in_bounds(value, bound):
    """``value`` inside ±bound, NaN read as 0: where an ended episode's reading of a diverged state lands in the
    observation space (one float; the batch applies it to the few envs that ended)."""
    if value != value:
        return 0.0
    return -bound if value < -bound else (bound if value > bound else value)
