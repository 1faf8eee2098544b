"""The task around the physics: timing, limits, start distribution and reward.

Both :class:`~segway_gym.envs.SegwayEnv` and the batched env build a
:class:`SegwayTask` from the same keyword arguments, so they validate alike and
define the same MDP.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from segway_gym.envs.reward import RewardWeights
from segway_gym.sim.params import SegwayParams

STATE_NAMES = ("x", "phi", "x_dot", "phi_dot")

MAX_EPISODE_STEPS = 1000
"""Steps per episode of the registered envs (10 s at the default dt); gym.make's TimeLimit."""


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be finite and positive, got {value!r}")
    return value


def _reset_noise(value) -> tuple[float, float, float, float]:
    message = f"reset_noise must be one or four finite non-negative numbers, got {value!r}"
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(message) from error
    if array.shape not in ((), (1,), (4,)) or not np.all(np.isfinite(array)) or np.any(array < 0):
        raise ValueError(message)
    return tuple(float(v) for v in np.broadcast_to(array.reshape(-1), (4,)))


def is_terminal(x, phi, tilt_limit, track_limit):
    """The episode ends once |phi| > tilt_limit or |x| > track_limit (or the state is NaN).

    Plain comparisons, so it serves floats, numpy arrays and numba alike; ``^ True``
    negates a bool and a bool array in the same way.
    """
    return ((abs(phi) <= tilt_limit) & (abs(x) <= track_limit)) ^ True


def positive_int(name: str, value) -> int:
    """``value`` as an int if it is a positive integer (bools refused), else ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_render_mode(render_mode, render_modes) -> None:
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {render_modes} or None, got {render_mode!r}")


@dataclass(frozen=True)
class SegwayTask:
    """Validated settings of one Segway task (see :class:`SegwayEnv` for their meaning)."""

    params: SegwayParams = field(default_factory=SegwayParams)
    dt: float = 0.01
    substeps: int = 1
    weights: RewardWeights = field(default_factory=RewardWeights)
    tilt_limit: float = 0.5
    track_limit: float = 3.0
    reset_noise: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)

    @classmethod
    def from_kwargs(
        cls,
        params: SegwayParams | dict | None = None,
        dt: float = 0.01,
        substeps: int = 1,
        tilt_limit: float = 0.5,
        track_limit: float = 3.0,
        reset_noise: float | Sequence[float] = 0.1,
        **reward_weights: float,
    ) -> SegwayTask:
        if params is None:
            params = SegwayParams()
        elif isinstance(params, dict):
            params = SegwayParams(**params)
        elif not isinstance(params, SegwayParams):
            raise ValueError(f"params must be a SegwayParams or a dict of its fields, got {params!r}")
        unknown = set(reward_weights) - set(RewardWeights.__dataclass_fields__)
        if unknown:
            raise TypeError(f"unexpected keyword argument(s): {', '.join(sorted(unknown))}")
        noise = _reset_noise(reset_noise)
        task = cls(
            params=params,
            dt=_positive("dt", dt),
            substeps=positive_int("substeps", substeps),
            weights=RewardWeights(**reward_weights),
            tilt_limit=_positive("tilt_limit", tilt_limit),
            track_limit=_positive("track_limit", track_limit),
            reset_noise=noise,
        )
        if task.reset_noise[0] > task.track_limit or task.reset_noise[1] > task.tilt_limit:
            raise ValueError("reset_noise must keep the start inside tilt_limit and track_limit")
        return task

    def observation_high(self) -> np.ndarray:
        """Observation bounds: twice the termination limits, so terminal states fit (as CartPole).

        The rates have no physical bound; the largest float32 stands in for infinity, as in CartPole.
        """
        unbounded = np.finfo(np.float32).max
        return np.array([2 * self.track_limit, 2 * self.tilt_limit, unbounded, unbounded], dtype=np.float32)

    def validate_start(self, state, shape=(4,)) -> np.ndarray:
        """A start state from ``reset(options={"state": ...})`` as float64, or ValueError."""
        try:
            array = np.array(state, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"options['state'] must be numbers of shape {shape}, got {state!r}") from error
        if array.shape != shape:
            raise ValueError(f"options['state'] must have shape {shape} ({', '.join(STATE_NAMES)}), got {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"options['state'] must be finite, got {state!r}")
        x, phi = array[..., 0], array[..., 1]
        if np.any(np.abs(x) > self.track_limit) or np.any(np.abs(phi) > self.tilt_limit):
            raise ValueError(
                f"options['state'] must start inside |x| <= track_limit ({self.track_limit}) "
                f"and |phi| <= tilt_limit ({self.tilt_limit})"
            )
        return array

    def sample_start(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Uniform start states in ±reset_noise, shape (4,) or (size, 4)."""
        noise = np.asarray(self.reset_noise)
        shape = (4,) if size is None else (size, 4)
        return rng.uniform(-noise, noise, size=shape)

    def env_kwargs(self) -> dict:
        """Keyword arguments that rebuild this task (for saved configs)."""
        return {
            "params": self.params.as_dict(),
            "dt": self.dt,
            "substeps": self.substeps,
            "tilt_limit": self.tilt_limit,
            "track_limit": self.track_limit,
            "reset_noise": list(self.reset_noise),
            **self.weights.as_dict(),
        }
