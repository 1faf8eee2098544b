"""Paths on the floor for the two-wheeled Segway to follow: drawn from the seed, and the errors to them.

A path is a smooth curve through the origin, starting along the floor's x axis,
whose curvature is a sum of sines of its arc length s::

    κ(s) = max_curvature · Σ_j w_j·sin(2π·s/λ_j + θ_j) / Σ_j w_j

with weights w_j uniform in (0, 1], wavelengths λ_j uniform in
``path_wavelength`` and phases θ_j uniform in [0, 2π): a road of bends and
straights, never tighter than a radius of 1/max_curvature. Each episode draws
its own (3 uniforms per sine), and the path is kept as points every
``path_spacing`` metres, enough for the whole episode at three times the path
speed.

The machine's errors to the path are measured at the path point nearest to
the axle's midpoint, searched in a window around the last one that covers a
step at :data:`MAX_SPEED` (a path may come back near itself, and the window
keeps the nearest point moving along it; at a reset the whole path is
searched): the cross-track error (the signed distance from the path's tangent
there, positive with the machine to the path's left), the heading error (the
machine's heading minus the path's, wrapped to [-π, π)), the arc length
reached, and the points ``lookahead`` metres further along the path, in the
machine's own frame (forward, left).

The functions take batches, arrays with one row per env, except
:func:`follow`, the single env's search and errors on one path with Python
floats; both measure with the one formula of :func:`in_frame`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from segway_gym.sim.validation import interval, numbers, positive

SINES = 3
"""Sines summed in a path's curvature."""

MAX_SPEED = 5.0
"""m/s: the fastest the nearest path point is assumed to move along the path (more than twice any command):
what the search window of one step must cover."""


def wrap_angle(angle):
    """``angle`` (rad) wrapped to [-π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PathModel:
    """The paths of the path-following task (see the module docstring)."""

    path_speed: float = 1.0
    """m/s: the speed to keep along the path."""
    max_curvature: float = 0.4
    """1/m: the tightest bend (a 2.5 m radius: 0.4 rad/s of yaw at 1 m/s)."""
    path_wavelength: tuple[float, float] = (4.0, 16.0)
    """m: [low, high] of the sines' wavelengths along the path."""
    path_spacing: float = 0.1
    """m between the points the path is kept as."""
    path_limit: float = 1.0
    """m: a cross-track error beyond it ends the episode (the machine has left the path)."""
    lookahead: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0)
    """m along the path beyond the nearest point: the points the observation shows."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "path_speed", positive("path_speed", self.path_speed, 10.0, "m/s"))
        set_(self, "max_curvature", positive("max_curvature", self.max_curvature, 10.0, "1/m"))
        set_(self, "path_wavelength", interval("path_wavelength", self.path_wavelength, 0.1, 1e4, "m"))
        if self.path_wavelength[0] <= 0.0:
            raise ValueError(f"path_wavelength must be positive, got {self.path_wavelength!r}")
        set_(self, "path_spacing", positive("path_spacing", self.path_spacing, 1.0, "m"))
        set_(self, "path_limit", positive("path_limit", self.path_limit, 100.0, "m"))
        count = len(self.lookahead) if isinstance(self.lookahead, (list, tuple, np.ndarray)) else 0
        if not 1 <= count <= 16:
            raise ValueError(f"lookahead must be 1 to 16 distances (m), got {self.lookahead!r}")
        set_(self, "lookahead", numbers("lookahead", self.lookahead, count, 0.0, 100.0, broadcast=False, unit="m"))

    draws = 3 * SINES
    """Uniform draws per path: a weight, a wavelength and a phase per sine."""

    def window(self, dt: float) -> tuple[int, int]:
        """The path points searched for the nearest one after a step of ``dt`` s, from and to the last nearest
        one: a step at :data:`MAX_SPEED` either way, twice over, and two points more."""
        reach = int(math.ceil(2.0 * MAX_SPEED * dt / self.path_spacing)) + 2
        return -reach, reach + 1

    def points(self, duration: float) -> int:
        """How many points a path of an episode of ``duration`` s keeps: three times the path speed's
        distance and the farthest lookahead."""
        length = 3.0 * self.path_speed * duration + max(self.lookahead)
        return int(math.ceil(length / self.path_spacing)) + 1

    def from_uniforms(self, uniforms: np.ndarray, duration: float) -> np.ndarray:
        """The paths of ``count`` episodes from (count, :attr:`draws`) uniforms: (count, points, 3) of the
        floor's x, y (m) and the path's heading (rad) at each point."""
        path = np.zeros((len(uniforms), self.points(duration), 3))
        curve_into(path, uniforms, self.max_curvature, *self.path_wavelength, self.path_spacing)
        return path

    @property
    def lookahead_steps(self) -> np.ndarray:
        """The lookahead distances in path points."""
        return np.round(np.asarray(self.lookahead) / self.path_spacing).astype(np.int64)

    def env_kwargs(self) -> dict:
        return {"path_speed": self.path_speed, "max_curvature": self.max_curvature,
                "path_wavelength": list(self.path_wavelength), "path_spacing": self.path_spacing,
                "path_limit": self.path_limit, "lookahead": list(self.lookahead)}


def running_sums(values, out):
    """``out[:, j] = values[:, 0] + ... + values[:, j]``, row by row, in that order (numpy's ``cumsum``; the
    compiled batch passes a loop of its own, :mod:`segway_gym.envs.two_wheel.kernels`)."""
    np.cumsum(values, axis=1, out=out)


def curve_into(path, uniforms, max_curvature, wavelength_low, wavelength_high, spacing, sin=np.sin, cos=np.cos):
    """Write into ``path`` (count, points, 3, zeros) the x, y (m) and heading (rad) of the curves of ``count``
    episodes from their (count, :attr:`PathModel.draws`) ``uniforms`` (the module docstring's curvature).

    Array operations that numba compiles as they are, so that the compiled batch draws its paths with this
    very function (:mod:`segway_gym.envs.two_wheel.kernels`), with ``sin`` and ``cos`` of arrays of its own:
    :mod:`segway_gym.sim.trig`'s element by element, a fifth of the C library's time."""
    points = path.shape[1]
    weights = 1.0 - uniforms[:, 0:SINES]  # in (0, 1]
    wavelengths = wavelength_low + (wavelength_high - wavelength_low) * uniforms[:, SINES:2 * SINES]
    phases = 2.0 * math.pi * uniforms[:, 2 * SINES:3 * SINES]
    s = spacing * np.arange(points).reshape((1, points))
    # The weighted sines summed one by one, in the order a reduction over them adds: the same numbers as
    # numpy's sum over a (count, points, sines) array, at two thirds of its time.
    waves = weights[:, 0:1] * sin(2.0 * math.pi * s / wavelengths[:, 0:1] + phases[:, 0:1])
    total = weights[:, 0:1].copy()
    for k in range(1, SINES):
        waves += weights[:, k:k + 1] * sin(2.0 * math.pi * s / wavelengths[:, k:k + 1] + phases[:, k:k + 1])
        total += weights[:, k:k + 1]
    curvature = max_curvature * waves / total
    # The heading by the trapezoid rule, the points along each chord at its middle heading: exact for
    # piecewise-constant curvature, and within spacing² of the curve otherwise.
    heading = np.zeros_like(curvature)
    running_sums(0.5 * spacing * (curvature[:, 1:] + curvature[:, :-1]), heading[:, 1:])
    middle = 0.5 * (heading[:, 1:] + heading[:, :-1])
    running_sums(spacing * cos(middle), path[:, 1:, 0])
    running_sums(spacing * sin(middle), path[:, 1:, 1])
    path[:, :, 2] = heading


def in_frame(dx, dy, heading, cos, sin):
    """``(forward, left)``: the floor vector (dx, dy) in the frame of a ``heading`` (rad); floats with ``math``'s
    cos and sin, arrays with numpy's. The one formula of every error: the cross-track error is the machine's
    offset from the path point to the left of the path's heading, the progress the part along it, the
    lookahead points the path ahead seen along the machine's heading."""
    c, s = cos(heading), sin(heading)
    return dx * c + dy * s, dy * c - dx * s


def _gather(paths: np.ndarray, index: np.ndarray, column: int) -> np.ndarray:
    """``paths[i, index[i, ...], column]`` for each row i, by flat indices: a third of the time of numpy's
    fancy indexing over the three axes."""
    count, points = paths.shape[:2]
    rows = np.arange(count).reshape((count,) + (1,) * (index.ndim - 1))
    return np.ravel(paths).take((rows * points + index) * 3 + column)


def nearest(paths: np.ndarray, index: np.ndarray, x, y, window: tuple[int, int]) -> np.ndarray:
    """The index of each env's path point nearest to (x, y), among ``index + range(*window)`` (clipped to the
    path; :meth:`PathModel.window`)."""
    count, points = paths.shape[:2]
    window = np.clip(index[:, None] + np.arange(*window)[None, :], 0, points - 1)
    dx = _gather(paths, window, 0) - np.reshape(x, (count, 1))
    dy = _gather(paths, window, 1) - np.reshape(y, (count, 1))
    return window[np.arange(count), np.argmin(dx * dx + dy * dy, axis=1)]


def errors(paths: np.ndarray, index: np.ndarray, x, y, heading, model: PathModel):
    """``(cross_track, heading_error, progress, ahead)`` of each env at the path point ``index`` (its nearest):
    m, rad, m along the path (to the foot of the perpendicular), and (count, 2·len(lookahead)) of the
    lookahead points' (forward, left) in the machine's frame (m)."""
    count, points = paths.shape[:2]
    x, y, heading = (np.reshape(np.asarray(v, dtype=np.float64), count) for v in (x, y, heading))
    px, py, path_heading = (_gather(paths, index, column) for column in range(3))
    along, cross_track = in_frame(x - px, y - py, path_heading, np.cos, np.sin)
    ahead_index = np.minimum(index[:, None] + model.lookahead_steps[None, :], points - 1)
    ahead = np.empty((count, 2 * len(model.lookahead)))
    ahead[:, 0::2], ahead[:, 1::2] = in_frame(_gather(paths, ahead_index, 0) - x[:, None],
                                              _gather(paths, ahead_index, 1) - y[:, None],
                                              heading[:, None], np.cos, np.sin)
    return cross_track, wrap_angle(heading - path_heading), index * model.path_spacing + along, ahead


def follow_into(path, index, x, y, heading, low, high, lookahead_steps, path_spacing, ahead, cos=math.cos,
                sin=math.sin):
    """One env's :func:`nearest` and :func:`errors` in plain loops: the path point nearest to (x, y) among
    ``index + low`` to ``index + high - 1`` (clipped to the path), and the errors there: ``(index, cross_track,
    heading_error, progress)``, the lookahead points' (forward, left) pairs written into ``ahead``.

    ``path``: (points, 3) rows of x, y, heading (an array, or a list of lists); ``lookahead_steps``: the
    lookahead distances in points (:attr:`PathModel.lookahead_steps`). The single env calls it with ``math``'s
    cos and sin, and numba compiles it for the batch (:mod:`segway_gym.envs.two_wheel.kernels`): the same search
    as :func:`nearest` (the first of equal distances, as numpy's argmin) and the same :func:`in_frame`.
    """
    points = len(path)
    first, last = max(index + low, 0), min(index + high, points)
    index, best = first, math.inf
    for j in range(first, last):
        dx, dy = path[j][0] - x, path[j][1] - y
        distance = dx * dx + dy * dy
        if distance < best:
            index, best = j, distance
    point = path[index]
    along, cross_track = in_frame(x - point[0], y - point[1], point[2], cos, sin)
    for k in range(len(lookahead_steps)):
        ahead_point = path[min(index + lookahead_steps[k], points - 1)]
        ahead[2 * k], ahead[2 * k + 1] = in_frame(ahead_point[0] - x, ahead_point[1] - y, heading, cos, sin)
    return index, cross_track, wrap_angle(heading - point[2]), index * path_spacing + along
