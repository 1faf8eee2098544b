"""What the rider asks for: a wheel speed to reach and hold, or a position to go to and stop at.

A command is a piecewise-constant reference r(t): its first level at the
reset, then a new level after each hold. Levels are uniform in
``command_range`` (m/s for a speed, m for a position) and holds uniform in
``command_hold`` (s); with ``command_ramp`` > 0 the reference moves towards
each new level at that rate (m/s² or m/s) instead of jumping. Every episode
draws its whole schedule at the reset, ``segments`` levels and holds through
the env's generator, enough for ``command_horizon`` seconds (by default the
whole registered episode, which the task works out from its dt); after that
the last level holds.

The reference enters the task in two places: the reward's position and
velocity terms measure the error to it (:func:`segway_gym.envs.planar.reward.cost_terms`),
and the observation shows it after the state. Like the physics, the
functions here serve floats and numpy arrays.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from segway_gym.sim.validation import interval, non_negative, positive

COMMAND_KINDS = ("none", "velocity", "position")
"""``command``: no reference (balance at the origin), a wheel speed, a wheel position."""

STATE_COLUMNS = {"position": 0, "velocity": 2}
"""The state component (x or x_dot) that each kind of command is a reference for."""

MAX_SEGMENTS = 10_000
"""The most levels an episode may draw (command_horizon / command_hold[0] + 1)."""


@dataclass(frozen=True)
class CommandModel:
    """The reference of a tracking task (see the module docstring); ``command="none"`` turns it off."""

    command: str = "none"
    """The env argument that says what the rider commands: ``"none"``, ``"velocity"`` (x_dot, m/s) or
    ``"position"`` (x, m). Code reads it as :attr:`kind` (None when there is no command), the one name
    every env, controller and renderer uses for it; the values themselves are ``info["command"]``."""
    command_range: tuple[float, float] = (-1.0, 1.0)
    """[low, high] of each level (m/s or m)."""
    command_hold: tuple[float, float] = (2.0, 4.0)
    """s: [low, high] of how long each level holds."""
    command_ramp: float = 0.0
    """How fast the reference moves to a new level (m/s² or m/s); 0: it jumps."""
    command_horizon: float | None = None
    """s: how long the drawn schedule lasts, then the last level holds. None (the default): the registered
    episode, ``MAX_EPISODE_STEPS`` steps of the task's dt, which :class:`~segway_gym.envs.planar.task.SegwayTask`
    fills in (10 s at the default dt, 20 s at dt = 0.02)."""

    def __post_init__(self) -> None:
        if self.command not in COMMAND_KINDS:
            raise ValueError(f"command must be one of {COMMAND_KINDS}, got {self.command!r}")
        set_ = object.__setattr__
        set_(self, "command_range", interval("command_range", self.command_range, -1e6, 1e6))
        set_(self, "command_hold", interval("command_hold", self.command_hold, 1e-3, 1e6, "s"))
        set_(self, "command_ramp", non_negative("command_ramp", self.command_ramp, 1e6))
        if self.command_horizon is not None:
            set_(self, "command_horizon", positive("command_horizon", self.command_horizon, 1e6, "s"))
        if self.enabled and self.command_horizon is not None and self.segments > MAX_SEGMENTS:
            raise ValueError(f"command_horizon / command_hold[0] must be at most {MAX_SEGMENTS - 1} levels, "
                             f"got {self.command_horizon} s / {self.command_hold[0]} s")

    @property
    def enabled(self) -> bool:
        return self.command != "none"

    @property
    def kind(self) -> str | None:
        """``"velocity"`` or ``"position"``; None when there is no command."""
        return self.command if self.enabled else None

    @property
    def segments(self) -> int:
        """Levels drawn per episode: enough to cover ``command_horizon`` with the shortest holds."""
        if self.command_horizon is None:
            raise ValueError("command_horizon is unknown until a task with its dt fills it in")
        return 1 + math.ceil(self.command_horizon / self.command_hold[0])

    @property
    def draws(self) -> int:
        """Uniform draws per episode: a level and a hold for each segment (none when off)."""
        return 2 * self.segments if self.enabled else 0

    def from_uniforms(self, uniforms: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The schedules of ``count`` episodes from (count, draws) uniforms: ``(starts, levels)``, each
        (segments, count); segment j holds from step ``starts[j]`` on (``starts[0]`` is 0)."""
        count, segments = len(uniforms), self.segments
        pairs = uniforms.reshape(count, segments, 2)
        low, high = self.command_range
        levels = low + (high - low) * pairs[:, :, 0]
        hold_low, hold_high = self.command_hold
        holds = np.maximum(1, np.round((hold_low + (hold_high - hold_low) * pairs[:, :, 1]) / dt)).astype(np.int64)
        starts = np.zeros((count, segments), dtype=np.int64)
        np.cumsum(holds[:, :-1], axis=1, out=starts[:, 1:])
        return np.ascontiguousarray(starts.T), np.ascontiguousarray(levels.T)

    def max_change(self, dt: float) -> float:
        """The most the reference moves in one step (inf: it jumps to each level)."""
        return self.command_ramp * dt if self.command_ramp > 0 else math.inf

    def env_kwargs(self) -> dict:
        return {"command": self.command, "command_range": list(self.command_range),
                "command_hold": list(self.command_hold), "command_ramp": self.command_ramp,
                "command_horizon": self.command_horizon}


def cost_references(kind: str | None, command):
    """(x_ref, v_ref) of the cost under a command of ``kind`` (:data:`COMMAND_KINDS`): the command where it
    applies, 0 elsewhere (the origin, at rest)."""
    return (command if kind == "position" else 0.0, command if kind == "velocity" else 0.0)


def level_at(step, starts, levels):
    """The level in force at ``step`` of the schedule ``(starts, levels)``, (segments,) for one episode
    or (segments, N) with ``step`` (N,) for a batch. One episode's schedule may also be two lists (a
    bisection then finds the segment, a tenth of numpy's time on a few levels)."""
    if isinstance(starts, list):
        return levels[bisect.bisect_right(starts, step) - 1]
    segment = (np.asarray(starts) <= step).sum(axis=0) - 1
    if np.ndim(levels) == 1:
        return float(levels[segment])
    return np.take_along_axis(levels, segment[None], axis=0)[0]


NEVER = np.iinfo(np.int64).max
"""The batch's :func:`next_start` past a schedule's last start."""


def next_start(step, starts):
    """The first start after ``step`` of a schedule's ``starts``, or never (infinity; :data:`NEVER` for a batch)
    past its last: until then the level in force stays the same. One episode's starts as a list (bisected, as
    :func:`level_at` does), or (segments, N) integer starts with ``step`` (N,) for a batch."""
    if isinstance(starts, list):
        following = bisect.bisect_right(starts, step)
        return starts[following] if following < len(starts) else math.inf
    return np.where(starts > step, starts, NEVER).min(axis=0)


def next_reference(reference, step, schedule, max_change, minimum=min, maximum=max):
    """The reference at ``step``: the level the schedule ``(starts, levels)`` has in force then
    (:func:`level_at`), or ``max_change`` closer to it from ``reference`` (a ramp). Floats for one episode,
    arrays for a batch; ``minimum``/``maximum``: ``min``/``max`` or numpy's."""
    level = level_at(step, *schedule)
    return reference + minimum(maximum(level - reference, -max_change), max_change)
