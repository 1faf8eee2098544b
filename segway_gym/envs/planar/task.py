"""The task around the physics: timing, limits, start distribution, reward, disturbances and spaces.

:class:`~segway_gym.envs.SegwayEnv` and the batched env both build a
:class:`SegwayTask` from the same keyword arguments, so they validate alike,
define the same MDP and have the same spaces. The task's fields (and those of
the models it holds) are the only place where the env defaults are written.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from gymnasium import spaces

from segway_gym.envs.core.commands import CommandModel
from segway_gym.envs.core.contract import MAX_EPISODE_STEPS, MAX_START_RATE, OBSERVATION_BOUND
from segway_gym.envs.planar.reward import RewardWeights
from segway_gym.sim.disturbances import ActuatorModel, MachineRandomization, PushModel, SensorModel
from segway_gym.sim.params import SegwayParams, as_params
from segway_gym.sim.validation import integer, number, numbers, positive

STATE_NAMES = ("x", "phi", "x_dot", "phi_dot")

GROUPS = {"weights": RewardWeights, "machine": MachineRandomization, "sensor": SensorModel,
          "actuator": ActuatorModel, "pushes": PushModel, "commands": CommandModel}
"""The task's fields that are models of their own; their fields are env keyword arguments too."""


def is_terminal(x, phi, tilt_limit, track_limit):
    """The episode ends once ``|phi|`` > tilt_limit or ``|x|`` > track_limit (or the state is NaN).

    Plain comparisons, so it serves floats, numpy arrays and numba alike; ``^ True``
    negates a bool and a bool array in the same way.
    """
    return ((abs(phi) <= tilt_limit) & (abs(x) <= track_limit)) ^ True


@dataclass(frozen=True)
class Episodes:
    """What each new episode draws: start states (count, 4), and, where those models are on, the randomised
    machine fields (len(machine.rows), count), the tilt biases (count,), the first pushes (start, end, force)
    and the command schedules (starts, levels), each (segments, count)."""

    start: np.ndarray
    machine: np.ndarray | None
    tilt_bias: np.ndarray | None
    push: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    command: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class SegwayTask:
    """Validated settings of one Segway task; :class:`~segway_gym.envs.SegwayEnv`'s docstring is their manual.

    ``SegwayTask.from_kwargs(**env_kwargs)`` builds it from the envs' flat keyword
    arguments: its own fields, and the fields of each model in :data:`GROUPS`.

    >>> task = SegwayTask.from_kwargs(dt=0.02, tilt_weight=5.0, action_delay=1, observe_actions=1)
    >>> task.dt, task.weights.tilt_weight, task.actuator.action_delay
    (0.02, 5.0, 1)
    >>> task.observation_space().shape        # the state and the last action
    (5,)
    >>> SegwayTask.from_kwargs(tilt_limit=4)
    Traceback (most recent call last):
    ...
    ValueError: tilt_limit must be a finite number in (0, 3.14159] rad, got 4.0
    """

    params: SegwayParams = field(default_factory=SegwayParams)
    """The (nominal) machine."""
    dt: float = 0.01
    """s per env step; the action is held for dt."""
    substeps: int = 1
    """RK4 steps per env step."""
    tilt_limit: float = 0.5
    """rad: ``|phi|`` beyond it ends the episode (0.5 rad, 29°)."""
    track_limit: float = 3.0
    """m: ``|x|`` beyond it ends the episode."""
    reset_noise: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)
    """Each start component is uniform in ±reset_noise (m, rad, m/s, rad/s); one number or four."""
    observe_actions: int = 0
    """How many of the last actions (most recent first) follow the state in the observation."""
    weights: RewardWeights = field(default_factory=RewardWeights)
    machine: MachineRandomization = field(default_factory=MachineRandomization)
    sensor: SensorModel = field(default_factory=SensorModel)
    actuator: ActuatorModel = field(default_factory=ActuatorModel)
    pushes: PushModel = field(default_factory=PushModel)
    commands: CommandModel = field(default_factory=CommandModel)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "params", as_params(self.params))
        set_(self, "dt", number("dt", self.dt, 1e-5, 1.0, unit="s"))
        set_(self, "substeps", integer("substeps", self.substeps, 1, 1000))
        set_(self, "tilt_limit", positive("tilt_limit", self.tilt_limit, math.pi, "rad"))
        set_(self, "track_limit", positive("track_limit", self.track_limit, 1e6, "m"))
        set_(self, "reset_noise", numbers("reset_noise", self.reset_noise, 4, 0.0, MAX_START_RATE))
        set_(self, "observe_actions", integer("observe_actions", self.observe_actions, 0, 100))
        for name, model in GROUPS.items():
            if not isinstance(getattr(self, name), model):
                raise ValueError(f"{name} must be a {model.__name__}, got {getattr(self, name)!r}")
        if self.commands.command_horizon is None:  # the schedule covers the registered episode at this dt
            set_(self, "commands", dataclasses.replace(self.commands, command_horizon=MAX_EPISODE_STEPS * self.dt))
        if self.reset_noise[0] > self.track_limit or self.reset_noise[1] > self.tilt_limit:
            raise ValueError("reset_noise must keep the start inside tilt_limit and track_limit")
        if self.commands.kind == "position" and max(map(abs, self.commands.command_range)) > self.track_limit:
            raise ValueError(f"command_range must keep the targets inside track_limit ({self.track_limit} m), "
                             f"got {list(self.commands.command_range)}")

    @classmethod
    def from_kwargs(cls, **kwargs) -> SegwayTask:
        """The task of the envs' keyword arguments; an unknown name is a TypeError, a bad value a ValueError."""
        own = {f.name for f in dataclasses.fields(cls)} - set(GROUPS)
        grouped: dict[str, dict] = {name: {} for name in GROUPS}
        task_kwargs = {}
        for key, value in kwargs.items():
            if key in own:
                task_kwargs[key] = value
                continue
            group = next((name for name, model in GROUPS.items() if key in model.__dataclass_fields__), None)
            if group is None:
                raise TypeError(f"unexpected keyword argument {key!r}")
            grouped[group][key] = value
        return cls(**task_kwargs, **{name: GROUPS[name](**values) for name, values in grouped.items()})

    def env_kwargs(self) -> dict:
        """Keyword arguments that rebuild this task (for saved configs and reports)."""
        kwargs = {"params": self.params.as_dict(), "dt": self.dt, "substeps": self.substeps,
                  "tilt_limit": self.tilt_limit, "track_limit": self.track_limit,
                  "reset_noise": list(self.reset_noise), "observe_actions": self.observe_actions,
                  **self.weights.as_dict()}
        for name in ("machine", "sensor", "actuator", "pushes", "commands"):
            kwargs.update(getattr(self, name).env_kwargs())
        return kwargs

    def with_sensor(self, obs_noise=None, tilt_bias=None) -> SegwayTask:
        """This task with other sensor noise levels or tilt bias range: what a curriculum over them changes
        between episodes. The same components must stay noisy and the bias on or off, since the envs draw
        (and so lay out their random streams) by them; a change that would alter that is a ValueError.

        >>> task = SegwayTask.from_kwargs(obs_noise=[0, 0.003, 0.02, 0.02], tilt_bias=0.02)
        >>> task.with_sensor(obs_noise=[0, 0.03, 0.2, 0.2], tilt_bias=0.1).sensor.tilt_bias
        0.1
        >>> task.with_sensor(obs_noise=[0.01, 0.03, 0.2, 0.2])
        Traceback (most recent call last):
        ...
        ValueError: obs_noise must keep noise on the same components (1, 2, 3), got [0.01, 0.03, 0.2, 0.2]
        """
        changes = {}
        if obs_noise is not None:
            changes["obs_noise"] = obs_noise
        if tilt_bias is not None:
            changes["tilt_bias"] = tilt_bias
        sensor = dataclasses.replace(self.sensor, **changes)
        if sensor.noisy_components != self.sensor.noisy_components:
            components = ", ".join(map(str, self.sensor.noisy_components)) or "none"
            raise ValueError(f"obs_noise must keep noise on the same components ({components}), got {obs_noise!r}")
        if sensor.draws != self.sensor.draws:
            raise ValueError(f"tilt_bias must stay {'above' if self.sensor.draws else 'at'} 0 (it decides the "
                             f"episodes' draws), got {tilt_bias!r}")
        return dataclasses.replace(self, sensor=sensor)

    # Derived settings -------------------------------------------------------------------------
    @property
    def nominal(self) -> bool:
        """True when no disturbance model, no command and no action observation is on: Segway-v0's own MDP."""
        return not (self.machine.enabled or self.sensor.enabled or self.actuator.enabled or self.pushes.enabled
                    or self.commands.enabled or self.observe_actions)

    @property
    def history_length(self) -> int:
        """How many of the last actions the env keeps: enough for the delay and for the observation."""
        return max(self.actuator.action_delay + 1, self.observe_actions)

    # Spaces ----------------------------------------------------------------------------------
    @property
    def command_columns(self) -> int:
        """Observation columns after the state that show the command: 1 with a command, else 0."""
        return 1 if self.commands.enabled else 0

    def observation_space(self) -> spaces.Box:
        """The state (any float32), the command (within ``command_range``) if there is one, then the last
        ``observe_actions`` actions in [-1, 1]."""
        k = self.observe_actions
        low = [-OBSERVATION_BOUND] * 4 + [self.commands.command_range[0]] * self.command_columns + [-1.0] * k
        high = [OBSERVATION_BOUND] * 4 + [self.commands.command_range[1]] * self.command_columns + [1.0] * k
        return spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)

    @staticmethod
    def action_space() -> spaces.Box:
        """The motor torque as a fraction of ``max_torque``."""
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    # Starts and episodes ---------------------------------------------------------------------
    def validate_start(self, state, shape=(4,)) -> np.ndarray:
        """A start state from ``reset(options={"state": ...})`` as float64, or ValueError. As for actions, only
        real numbers are taken: strings, booleans, complex numbers and objects are refused, not converted."""
        try:
            given = np.asarray(state)
        except (TypeError, ValueError) as error:
            raise ValueError(f"options['state'] must be numbers of shape {shape}, got {state!r}") from error
        if given.dtype.kind not in "fiu":
            raise ValueError(f"options['state'] must be real numbers of shape {shape}, got {given.dtype} values: "
                             f"{state!r}")
        array = given.astype(np.float64)
        if array.shape != shape:
            raise ValueError(f"options['state'] must have shape {shape} ({', '.join(STATE_NAMES)}), got {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"options['state'] must be finite, got {state!r}")
        x, phi, rates = array[..., 0], array[..., 1], array[..., 2:]
        if np.any(np.abs(x) > self.track_limit) or np.any(np.abs(phi) > self.tilt_limit):
            raise ValueError(
                f"options['state'] must start inside |x| <= track_limit ({self.track_limit}) "
                f"and |phi| <= tilt_limit ({self.tilt_limit})"
            )
        if np.any(np.abs(rates) > MAX_START_RATE):
            raise ValueError(f"options['state'] must have |x_dot| and |phi_dot| <= {MAX_START_RATE:g} (m/s, rad/s)")
        return array

    def sample_start(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Uniform start states in ±reset_noise, shape (4,) or (size, 4)."""
        shape = (4,) if size is None else (size, 4)
        return self._start_from_uniforms(rng.random(shape))

    def _start_from_uniforms(self, uniforms: np.ndarray) -> np.ndarray:
        # numpy's own uniform(-noise, noise), to the bit, without its slower path for array bounds.
        low, span = self._start_bounds
        return low + span * uniforms

    @cached_property
    def _start_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        noise = np.asarray(self.reset_noise)
        return -noise, 2.0 * noise

    @cached_property
    def _episode_layout(self) -> tuple[int, int, int, int]:
        """Where each model's uniforms lie in an episode's draws: the machine's from, the bias's, the push's, the
        command's, width. (New models go last, so that an env without them draws what it always drew.)"""
        machine = 4 + self.machine.draws
        bias = machine + self.sensor.draws
        command = bias + (self.pushes.draws if self.pushes.enabled else 0)
        return 4, machine, bias, command, command + self.commands.draws

    def sample_episodes(self, rng: np.random.Generator, count: int, start: np.ndarray | None = None) -> Episodes:
        """The draws of ``count`` new episodes, in one call and one fixed layout that both envs share: per
        episode, the start, the machine, the tilt bias, the first push, the command schedule. On the perfect
        machine this is :meth:`sample_start`'s stream exactly. A given ``start`` replaces the drawn one (the
        draws are the same)."""
        machine_from, bias_from, push_from, command_from, width = self._episode_layout
        uniforms = rng.random((count, width))
        if start is None:
            start = self._start_from_uniforms(uniforms[:, :4])
        machine = self.machine.from_uniforms(uniforms[:, machine_from:bias_from]) if self.machine.enabled else None
        bias = self.sensor.bias_from_uniforms(uniforms[:, bias_from]) if self.sensor.draws else None
        push = (self.pushes.from_uniforms(np.zeros(count, dtype=np.int64), uniforms[:, push_from:command_from],
                                          self.dt) if self.pushes.enabled else None)
        command = self.commands.from_uniforms(uniforms[:, command_from:], self.dt) if self.commands.enabled else None
        return Episodes(start, machine, bias, push, command)

    def machine_array(self, count: int) -> np.ndarray:
        """The nominal machine repeated for ``count`` envs, shape (len(PARAM_FIELDS), count)."""
        return np.repeat(np.array(dataclasses.astuple(self.params))[:, None], count, axis=1)
