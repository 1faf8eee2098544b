"""What a real Segway has and the nominal model lacks: uncertain machines, sensors, a slow motor, pushes.

Each model is a frozen, validated dataclass whose field names are the env
keyword arguments that switch it on (all off by default), plus pure functions
that, like :mod:`segway_gym.sim.physics`, serve Python floats, numpy arrays and
numba alike, and the draws each needs from a ``numpy.random.Generator``. The
physics of each item, and where the realistic figures of ``SegwayRobust-v0``
come from, are on the project's physics page, ``docs/physics.md``.

* :class:`MachineRandomization`: each episode's machine drawn from ranges.
* :class:`SensorModel`: Gaussian noise per observed component, a per-episode
  tilt bias (an IMU mounted slightly off), a wheel encoder's quantised x.
* :class:`ActuatorModel`: a first-order torque lag (integrated with the
  mechanics, :func:`~segway_gym.sim.physics.integrate_lagged`), a pure delay
  of whole control steps, and torque noise.
* :class:`PushModel`: horizontal pushes on the body at its centre of gravity,
  arriving as a Poisson process; their generalised forces are part of
  :func:`~segway_gym.sim.physics.equations_of_motion`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from segway_gym.sim.params import PARAM_FIELDS, PARAM_LIMITS, SegwayParams
from segway_gym.sim.validation import integer, interval, non_negative, numbers, positive


def _set(instance, name, value) -> None:
    object.__setattr__(instance, name, value)


@dataclass(frozen=True)
class MachineRandomization:
    """A new machine every episode: each named :class:`SegwayParams` field uniform in its range.

    Fields that are not named keep the nominal machine's value (the env's ``params``).
    """

    param_ranges: tuple[tuple[str, float, float], ...] = ()
    """``{field: [low, high]}`` (or (field, low, high) triples), in the field's unit; each range inside
    :data:`~segway_gym.sim.params.PARAM_LIMITS` (or the field's own limits, ``MachineParams.limits``)."""

    fields: ClassVar[tuple[str, ...]] = PARAM_FIELDS
    """The machine's fields that may be drawn, in the order they are drawn."""
    machine_class: ClassVar[str] = "SegwayParams"
    params_class: ClassVar[type] = SegwayParams

    def __post_init__(self) -> None:
        ranges = self.param_ranges
        if ranges is None:
            ranges = ()
        if isinstance(ranges, dict):
            ranges = tuple((name, *bounds) if isinstance(bounds, (list, tuple)) else (name, bounds)
                           for name, bounds in ranges.items())
        if not isinstance(ranges, (list, tuple)):
            raise ValueError(f"param_ranges must map {self.machine_class} fields to [low, high], "
                             f"got {self.param_ranges!r}")
        checked = {}
        for item in ranges:
            if not isinstance(item, (list, tuple)) or len(item) != 3 or item[0] not in self.fields:
                raise ValueError(f"param_ranges must map {self.machine_class} fields ({', '.join(self.fields)}) "
                                 f"to [low, high], got {item!r}")
            name = item[0]
            checked[name] = interval(f"param_ranges[{name!r}]", item[1:], *self.params_class.limits(name))
        # Field order, so that the draws do not depend on how the mapping was written.
        _set(self, "param_ranges", tuple((name, *checked[name]) for name in self.fields if name in checked))

    @property
    def enabled(self) -> bool:
        return bool(self.param_ranges)

    @property
    def rows(self) -> list[int]:
        """The randomised fields' indices in :attr:`fields` (:data:`~segway_gym.sim.params.PARAM_FIELDS`)."""
        return [self.fields.index(name) for name, _, _ in self.param_ranges]

    @property
    def draws(self) -> int:
        """Uniform draws per episode: one per randomised field."""
        return len(self.param_ranges)

    def from_uniforms(self, uniforms: np.ndarray) -> np.ndarray:
        """The randomised fields of each machine, (len(rows), count), from (count, draws) uniforms in [0, 1)."""
        low, high = self._bounds
        return (low + (high - low) * uniforms).T  # numpy's own uniform(low, high), to the bit

    @functools.cached_property
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The ranges' lows and highs as arrays, built once."""
        return (np.array([low for _, low, _ in self.param_ranges]),
                np.array([high for _, _, high in self.param_ranges]))

    def machine(self, nominal: SegwayParams, values) -> SegwayParams:
        """The machine with the randomised fields set to ``values`` (one per field, in order)."""
        return nominal.replace(**{name: float(v) for (name, _, _), v in zip(self.param_ranges, values, strict=True)})

    def env_kwargs(self) -> dict:
        return {"param_ranges": {name: [low, high] for name, low, high in self.param_ranges}} if self.enabled else {}


@dataclass(frozen=True)
class SensorModel:
    """What the controller reads instead of the state: the state itself stays exact."""

    obs_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Standard deviation of zero-mean Gaussian noise on x, phi, x_dot, phi_dot (m, rad, m/s, rad/s),
    drawn every step; one number for all four or four numbers."""
    tilt_bias: float = 0.0
    """rad: each episode's constant IMU offset on phi, uniform in ±tilt_bias."""
    position_resolution: float = 0.0
    """m: a wheel encoder's step; x is read as the nearest multiple of it (0: exact)."""

    def __post_init__(self) -> None:
        _set(self, "obs_noise", numbers("obs_noise", self.obs_noise, 4, 0.0, 1e3))
        _set(self, "tilt_bias", non_negative("tilt_bias", self.tilt_bias, 1.0, "rad"))
        _set(self, "position_resolution", non_negative("position_resolution", self.position_resolution, 10.0, "m"))

    @property
    def noisy(self) -> bool:
        return any(self.obs_noise)

    @property
    def enabled(self) -> bool:
        return self.noisy or self.tilt_bias > 0 or self.position_resolution > 0

    @property
    def draws(self) -> int:
        """Uniform draws per episode: the tilt bias, if there is one."""
        return int(self.tilt_bias > 0)

    def bias_from_uniforms(self, uniforms: np.ndarray) -> np.ndarray:
        """Each episode's tilt bias (rad), uniform in ±tilt_bias, from (count,) uniforms in [0, 1)."""
        return -self.tilt_bias + (2.0 * self.tilt_bias) * uniforms

    @property
    def noisy_components(self) -> list[int]:
        """The observed components that get noise: only those are drawn, in order."""
        return [k for k, std in enumerate(self.obs_noise) if std > 0]

    def env_kwargs(self) -> dict:
        return {"obs_noise": list(self.obs_noise), "tilt_bias": self.tilt_bias,
                "position_resolution": self.position_resolution}


def sense(state, tilt_bias, noise, obs_noise, position_resolution, floor=math.floor):
    """The sensor reading of ``state``: quantised x, biased phi, Gaussian noise on each component.

    ``noise`` is four standard normal draws (floats or arrays), scaled by the
    standard deviations ``obs_noise``; ``floor`` is ``math.floor`` or ``numpy.floor``.
    """
    x, phi, x_dot, phi_dot = state
    if position_resolution > 0.0:
        x = position_resolution * floor(x / position_resolution + 0.5)
    return (x + obs_noise[0] * noise[0], phi + tilt_bias + obs_noise[1] * noise[1],
            x_dot + obs_noise[2] * noise[2], phi_dot + obs_noise[3] * noise[3])


@dataclass(frozen=True)
class ActuatorModel:
    """The motor between the policy's action and the torque on the wheel."""

    motor_time_constant: float = 0.0
    """s: the applied torque follows its command as a first-order lag (0: at once)."""
    action_delay: int = 0
    """Control steps between an action and the torque it commands (0: the same step)."""
    torque_noise: float = 0.0
    """N·m: standard deviation of Gaussian noise on each step's torque command."""

    def __post_init__(self) -> None:
        _set(self, "motor_time_constant", non_negative("motor_time_constant", self.motor_time_constant, 10.0, "s"))
        _set(self, "action_delay", integer("action_delay", self.action_delay, 0, 100))
        _set(self, "torque_noise", non_negative("torque_noise", self.torque_noise, PARAM_LIMITS[1], "N·m"))

    @property
    def enabled(self) -> bool:
        return self.motor_time_constant > 0 or self.action_delay > 0 or self.torque_noise > 0

    def env_kwargs(self) -> dict:
        return {"motor_time_constant": self.motor_time_constant, "action_delay": self.action_delay,
                "torque_noise": self.torque_noise}


def motor_command(action, max_torque, noise, torque_noise, minimum=min, maximum=max):
    """The torque command (N·m): ``action`` × ``max_torque`` plus ``torque_noise`` × a standard normal
    ``noise``, saturated at ±max_torque. ``minimum``/``maximum``: ``min``/``max`` or numpy's."""
    return minimum(maximum(action * max_torque + torque_noise * noise, -max_torque), max_torque)


@dataclass(frozen=True)
class PushModel:
    """Horizontal pushes on the body at its centre of gravity C (a shove from a passer-by, a gust).

    Pushes arrive as a Poisson process of rate ``push_rate`` while none is
    acting, so the number of idle steps before the next one is geometric; each
    has a magnitude uniform in ``push_force``, a random direction (±x on a track,
    any horizontal one on a floor) and lasts ``push_duration`` (rounded to whole
    steps, at least one).
    """

    push_rate: float = 0.0
    """Pushes per second while none is acting (0: no pushes)."""
    push_force: tuple[float, float] = (50.0, 150.0)
    """N: [low, high] of each push's magnitude."""
    push_duration: float = 0.2
    """s: how long each push lasts."""

    def __post_init__(self) -> None:
        _set(self, "push_rate", non_negative("push_rate", self.push_rate, 1e3, "1/s"))
        _set(self, "push_force", interval("push_force", self.push_force, 0.0, PARAM_LIMITS[1], "N"))
        _set(self, "push_duration", positive("push_duration", self.push_duration, 60.0, "s"))

    @property
    def enabled(self) -> bool:
        return self.push_rate > 0

    def duration_steps(self, dt: float) -> int:
        return max(1, round(self.push_duration / dt))

    draws = 3
    """Uniform draws per push: its idle steps, its magnitude, its direction."""

    def schedule(self, rng: np.random.Generator, now, dt: float):
        """The next push of each env, idle from step ``now`` (an int array): ``(start, end, force)``."""
        return self.from_uniforms(now, rng.random((len(now), self.draws)), dt)

    def from_uniforms(self, now, uniforms: np.ndarray, dt: float):
        """:meth:`schedule` from (count, 3) uniforms in [0, 1). The push acts during steps start <= t < end.

        The idle steps are geometric with success probability p = 1 - exp(-rate·dt), by inversion:
        1 + floor(log(1 - u) / log(1 - p)), where log(1 - p) = -rate·dt.
        """
        start, end, magnitude = self._timed(now, uniforms, dt)
        return start, end, magnitude * np.where(uniforms[:, 2] < 0.5, -1.0, 1.0)

    def floor_schedule(self, rng: np.random.Generator, now, dt: float):
        """The next push of each env on a floor, in any horizontal direction: ``(start, end, force_x, force_y)``
        (N, in the floor's axes), from the same three draws per push as :meth:`schedule`."""
        return self.floor_from_uniforms(now, rng.random((len(now), self.draws)), dt)

    def floor_from_uniforms(self, now, uniforms: np.ndarray, dt: float):
        """:meth:`floor_schedule` from (count, 3) uniforms: the timing and magnitude of :meth:`from_uniforms`,
        the direction uniform in [0, 2π) from the third."""
        start, end, magnitude = self._timed(now, uniforms, dt)
        direction = 2.0 * np.pi * uniforms[:, 2]
        return start, end, magnitude * np.cos(direction), magnitude * np.sin(direction)

    def _timed(self, now, uniforms: np.ndarray, dt: float):
        """``(start, end, magnitude)`` of each push from its first two uniforms."""
        idle = 1 + np.floor(np.log1p(-uniforms[:, 0]) / (-self.push_rate * dt)).astype(np.int64)
        start = now + idle - 1
        low, high = self.push_force
        return start, start + self.duration_steps(dt), low + (high - low) * uniforms[:, 1]

    def env_kwargs(self) -> dict:
        return {"push_rate": self.push_rate, "push_force": list(self.push_force), "push_duration": self.push_duration}


def push_at(step, start, end, force):
    """The push acting during step ``step``: ``force`` while start <= step < end, else 0 (N)."""
    return force * ((step >= start) & (step < end))


MODELS = (MachineRandomization, SensorModel, ActuatorModel, PushModel)
"""The disturbance models, each configured by the env keyword arguments that are its field names."""
