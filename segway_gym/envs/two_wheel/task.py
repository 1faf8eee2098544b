"""The tasks of the two-wheeled Segway: ride on a rider's commands, or follow a path on the floor.

:class:`~segway_gym.envs.TwoWheelEnv` and its batch build a :class:`TwoWheelTask`
from the same keyword arguments, so they validate alike, define the same MDP and
have the same spaces; its fields (and those of the models it holds) are the only
place where the defaults are written. The reward is the planar tasks' shape,
``alive_bonus - min(cost, max_cost)``, with the quadratic cost over what these
tasks measure (:func:`cost_terms`).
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
from segway_gym.envs.core.reward import Weights, tuple_of
from segway_gym.envs.two_wheel.paths import PathModel
from segway_gym.sim.disturbances import ActuatorModel, PushModel, SensorModel
from segway_gym.sim.params import as_params
from segway_gym.sim.two_wheel import STATE_NAMES, TwoWheelParams, TwoWheelRandomization
from segway_gym.sim.validation import integer, interval, non_negative, number, numbers, positive

GOALS = ("ride", "path")
"""``goal``: ride at the commanded speed and yaw rate, or follow a path on the floor."""

COST_TERMS = ("cost_tilt", "cost_tilt_rate", "cost_speed", "cost_yaw_rate", "cost_cross_track", "cost_heading",
              "cost_torque")
"""The cost terms of :func:`cost_terms`, by their ``info`` keys."""

SENSOR_NAMES = ("pitch", "pitch_rate", "speed", "yaw_rate")
"""What the machine measures of its state, the observation's first four columns (rad, rad/s, m/s, rad/s)."""


@dataclass(frozen=True, slots=True)
class TwoWheelWeights(Weights):
    """Weights of the two-wheeled tasks' reward (all non-negative; ``max_cost`` positive)."""

    alive_bonus: float = 1.0
    """Paid every step the Segway is up."""
    tilt_weight: float = 10.0
    """Per rad² of pitch φ (the planar tasks' tilt)."""
    tilt_rate_weight: float = 0.1
    """Per (rad/s)² of pitch rate φ̇."""
    speed_weight: float = 1.0
    """Per (m/s)² of speed error v - v_ref (the command, or the path speed)."""
    yaw_rate_weight: float = 0.5
    """Per (rad/s)² of yaw-rate error ψ̇ - ψ̇_cmd (riding only): 1 rad/s off costs half of max_cost."""
    cross_track_weight: float = 1.0
    """Per m² of distance from the path (path only): 1 m off costs max_cost."""
    heading_weight: float = 0.5
    """Per rad² of heading error to the path (path only)."""
    torque_weight: float = 0.1
    """Per unit² of the mean of the two squared actions (a = τ / max_torque)."""
    max_cost: float = 1.0
    """Cap on the per-step cost, which bounds the reward from below."""



TwoWheelWeightsTuple = tuple_of(TwoWheelWeights, "TwoWheelWeightsTuple")
TWO_WHEEL_WEIGHT_FIELDS = TwoWheelWeightsTuple._fields


def cost_terms(pitch, pitch_rate, speed_error, yaw_rate_error, cross_track, heading_error, left_action,
               right_action, weights: TwoWheelWeights):
    """The seven quadratic cost terms, in the order of :data:`COST_TERMS`, on errors the task measured (floats
    or arrays): the riding task has no cross-track or heading error (0), the path task no yaw-rate one."""
    return (weights.tilt_weight * pitch * pitch,
            weights.tilt_rate_weight * pitch_rate * pitch_rate,
            weights.speed_weight * speed_error * speed_error,
            weights.yaw_rate_weight * yaw_rate_error * yaw_rate_error,
            weights.cross_track_weight * cross_track * cross_track,
            weights.heading_weight * heading_error * heading_error,
            weights.torque_weight * 0.5 * (left_action * left_action + right_action * right_action))


def is_terminal(pitch, cross_track, tilt_limit, path_limit):
    """The episode ends once ``|pitch|`` > tilt_limit or ``|cross_track|`` > path_limit (or either is NaN);
    floats and arrays alike (``^ True`` negates a bool and a bool array)."""
    return ((abs(pitch) <= tilt_limit) & (abs(cross_track) <= path_limit)) ^ True


@dataclass(frozen=True)
class TwoWheelEpisodes:
    """What new episodes draw: start states (count, 7) and, by the goal, the command schedules of the speed
    and the yaw rate ((starts, levels), each (segments, count)) or the paths (count, points, 3)."""

    start: np.ndarray
    speed_command: tuple[np.ndarray, np.ndarray] | None = None
    yaw_rate_command: tuple[np.ndarray, np.ndarray] | None = None
    path: np.ndarray | None = None
    path_uniforms: np.ndarray | None = None  # (count, PathModel.draws): what the paths are built from
    tilt_bias: np.ndarray | None = None  # (count,): each episode's pitch offset (rad), where tilt_bias > 0
    machine: np.ndarray | None = None  # (len(param_ranges), count): the drawn fields, where param_ranges is set
    push: tuple[np.ndarray, ...] | None = None  # the first pushes (start, end, force_x, force_y), where push_rate > 0


@dataclass(frozen=True)
class TwoWheelTask:
    """Validated settings of a two-wheeled task; :class:`~segway_gym.envs.TwoWheelEnv`'s docstring is their manual.

    >>> task = TwoWheelTask.from_kwargs(goal="path", dt=0.02, cross_track_weight=2.0)
    >>> task.observation_space().shape          # 4 sensors, 2 errors, 4 lookahead points
    (14,)
    >>> TwoWheelTask.from_kwargs(goal="walk")
    Traceback (most recent call last):
    ...
    ValueError: goal must be one of ('ride', 'path'), got 'walk'
    """

    goal: str = "ride"
    """``"ride"`` (the commands) or ``"path"`` (the path)."""
    params: TwoWheelParams = field(default_factory=TwoWheelParams)
    """The machine."""
    dt: float = 0.01
    """s per env step; the actions are held for dt."""
    substeps: int = 1
    """RK4 steps per env step."""
    tilt_limit: float = 0.5
    """rad: ``|pitch|`` beyond it ends the episode."""
    reset_noise: tuple[float, ...] = (0.0, 0.0, 0.0, 0.1, 0.1, 0.1, 0.1)
    """Each start component is uniform in ±reset_noise, in the state's order (m, m, rad, rad, m/s, rad/s, rad/s);
    one number or seven."""
    speed_range: tuple[float, float] = (-1.5, 1.5)
    """m/s: [low, high] of each commanded speed (riding)."""
    yaw_rate_range: tuple[float, float] = (-1.0, 1.0)
    """rad/s: [low, high] of each commanded yaw rate (riding)."""
    command_hold: tuple[float, float] = (2.0, 4.0)
    """s: [low, high] of how long each command holds (riding; the speed and the yaw rate change apart)."""
    obs_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Standard deviation of Gaussian noise on each sensor reading, every step: pitch, pitch rate, speed, yaw
    rate (rad, rad/s, m/s, rad/s); one number or four (default 0)."""
    tilt_bias: float = 0.0
    """rad: each episode's constant IMU offset on the pitch reading, uniform in ±tilt_bias."""
    torque_noise: float = 0.0
    """N·m: standard deviation of Gaussian noise on each motor's torque command, every step, apart."""
    action_delay: int = 0
    """Control steps between an action and the torques it commands."""
    motor_time_constant: float = 0.0
    """s: each motor's torque follows its command as a first-order lag (0: at once)."""
    param_ranges: tuple[tuple[str, float, float], ...] = ()
    """``{field: [low, high]}`` of :class:`~segway_gym.sim.two_wheel.TwoWheelParams` fields: each episode's machine
    draws them uniformly (the rest is ``params``')."""
    push_rate: float = 0.0
    """Pushes per second on the body's centre of gravity, in any horizontal direction (0: none)."""
    push_force: tuple[float, float] = (50.0, 150.0)
    """N: [low, high] of each push's magnitude."""
    push_duration: float = 0.2
    """s: how long each push lasts."""
    observe_actions: int = 0
    """How many of the last actions (pairs, most recent first) follow in the observation."""
    weights: TwoWheelWeights = field(default_factory=TwoWheelWeights)
    path: PathModel = field(default_factory=PathModel)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.goal not in GOALS:
            raise ValueError(f"goal must be one of {GOALS}, got {self.goal!r}")
        set_(self, "params", as_params(self.params, TwoWheelParams))
        set_(self, "dt", number("dt", self.dt, 1e-5, 1.0, unit="s"))
        set_(self, "substeps", integer("substeps", self.substeps, 1, 1000))
        set_(self, "tilt_limit", positive("tilt_limit", self.tilt_limit, math.pi / 2, "rad"))
        set_(self, "reset_noise", numbers("reset_noise", self.reset_noise, 7, 0.0, MAX_START_RATE))
        set_(self, "speed_range", interval("speed_range", self.speed_range, -10.0, 10.0, "m/s"))
        set_(self, "yaw_rate_range", interval("yaw_rate_range", self.yaw_rate_range, -10.0, 10.0, "rad/s"))
        set_(self, "command_hold", interval("command_hold", self.command_hold, 1e-3, 1e6, "s"))
        # The planar envs' ranges for the same disturbances (segway_gym.sim.disturbances).
        set_(self, "obs_noise", numbers("obs_noise", self.obs_noise, 4, 0.0, 1e3))
        set_(self, "tilt_bias", non_negative("tilt_bias", self.tilt_bias, 1.0, "rad"))
        set_(self, "torque_noise", non_negative("torque_noise", self.torque_noise, 1e4, "N·m"))
        set_(self, "action_delay", integer("action_delay", self.action_delay, 0, 100))
        # The planar models validate them, as they do the planar envs' arguments of the same names.
        lag = ActuatorModel(motor_time_constant=self.motor_time_constant).motor_time_constant
        set_(self, "motor_time_constant", lag)
        set_(self, "param_ranges", TwoWheelRandomization(self.param_ranges).param_ranges)
        ranges = {name: (low, high) for name, low, high in self.param_ranges}
        nominal = self.params
        difference = ranges.get("wheel_radius_difference", (nominal.wheel_radius_difference,) * 2)
        smallest = ranges.get("wheel_radius", (nominal.wheel_radius,))[0]
        if max(abs(difference[0]), abs(difference[1])) >= smallest:  # every drawn machine must be one
            raise ValueError(f"param_ranges['wheel_radius_difference'] must stay less than the smallest "
                             f"wheel_radius ({smallest} m) in size, got {list(difference)}")
        pushes = PushModel(self.push_rate, self.push_force, self.push_duration)
        set_(self, "push_rate", pushes.push_rate)
        set_(self, "push_force", pushes.push_force)
        set_(self, "push_duration", pushes.push_duration)
        set_(self, "observe_actions", integer("observe_actions", self.observe_actions, 0, 100))
        for name, model in (("weights", TwoWheelWeights), ("path", PathModel)):
            if not isinstance(getattr(self, name), model):
                raise ValueError(f"{name} must be a {model.__name__}, got {getattr(self, name)!r}")
        self.commands  # noqa: B018 -- builds the schedules' models now, so a too-fine command_hold fails here
        if self.reset_noise[3] > self.tilt_limit:
            raise ValueError("reset_noise must keep the start's pitch inside tilt_limit")
        if self.goal == "path" and self.reset_noise[1] >= self.path.path_limit:
            raise ValueError("reset_noise must keep the start's y (the cross-track error) inside path_limit")

    @classmethod
    def from_kwargs(cls, **kwargs) -> TwoWheelTask:
        """The task of the envs' keyword arguments: its own fields, the reward weights and the path's fields;
        an unknown name is a TypeError, a bad value a ValueError."""
        own = {f.name for f in dataclasses.fields(cls)} - {"weights", "path"}
        path_fields = {f.name for f in dataclasses.fields(PathModel)}
        task_kwargs, weights, path = {}, {}, {}
        for key, value in kwargs.items():
            if key in own:
                task_kwargs[key] = value
            elif key in TWO_WHEEL_WEIGHT_FIELDS:
                weights[key] = value
            elif key in path_fields:
                path[key] = value
            else:
                raise TypeError(f"unexpected keyword argument {key!r}")
        return cls(**task_kwargs, weights=TwoWheelWeights(**weights), path=PathModel(**path))

    def env_kwargs(self) -> dict:
        """Keyword arguments that rebuild this task."""
        return {"goal": self.goal, "params": self.params.as_dict(), "dt": self.dt, "substeps": self.substeps,
                "tilt_limit": self.tilt_limit, "reset_noise": list(self.reset_noise),
                "speed_range": list(self.speed_range), "yaw_rate_range": list(self.yaw_rate_range),
                "command_hold": list(self.command_hold), "obs_noise": list(self.obs_noise), "tilt_bias": self.tilt_bias,
                "torque_noise": self.torque_noise, "action_delay": self.action_delay,
                "motor_time_constant": self.motor_time_constant, **self.machine.env_kwargs(),
                **self.pushes.env_kwargs(), "observe_actions": self.observe_actions, **self.weights.as_dict(),
                **self.path.env_kwargs()}

    # Derived settings -------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """s: the registered episode, ``MAX_EPISODE_STEPS`` steps of dt (what the schedules and paths cover)."""
        return MAX_EPISODE_STEPS * self.dt

    @cached_property
    def machine(self) -> TwoWheelRandomization:
        """The ranges each episode's machine is drawn from (off unless ``param_ranges`` names fields)."""
        return TwoWheelRandomization(self.param_ranges)

    @cached_property
    def pushes(self) -> PushModel:
        """The pushes on the body (off unless ``push_rate`` > 0)."""
        return PushModel(self.push_rate, self.push_force, self.push_duration)

    @property
    def perfect_machine(self) -> bool:
        """True when every episode has the nominal machine, motors that act at once and no pushes."""
        return not (self.machine.enabled or self.motor_time_constant > 0 or self.pushes.enabled)

    @property
    def history_length(self) -> int:
        """How many of the last actions the env keeps: enough for the delay and for the observation."""
        return max(self.action_delay + 1, self.observe_actions)

    @property
    def noisy_components(self) -> tuple[int, ...]:
        """The sensor readings that have noise (the only ones drawn, in this order)."""
        return tuple(k for k, sigma in enumerate(self.obs_noise) if sigma > 0)

    @property
    def path_limit(self) -> float:
        """m: the cross-track error that ends an episode (infinite when riding: there is no path)."""
        return self.path.path_limit if self.goal == "path" else math.inf

    @cached_property
    def commands(self) -> tuple[CommandModel, CommandModel]:
        """The schedules of the commanded speed and yaw rate (riding)."""
        return tuple(CommandModel("velocity", command_range=command_range, command_hold=self.command_hold,
                                  command_horizon=self.duration)
                     for command_range in (self.speed_range, self.yaw_rate_range))

    # Spaces ----------------------------------------------------------------------------------
    def observation_columns(self) -> tuple[str, ...]:
        """The observation's columns by name (units in the env's docstring)."""
        actions = [f"{wheel}_action_{j}" for j in range(self.observe_actions) for wheel in ("left", "right")]
        if self.goal == "ride":
            return (*SENSOR_NAMES, "speed_command", "yaw_rate_command", *actions)
        ahead = [f"{axis}_{distance:g}" for distance in self.path.lookahead for axis in ("forward", "left")]
        return (*SENSOR_NAMES, "cross_track", "heading_error", *ahead, *actions)

    def observation_space(self) -> spaces.Box:
        """The sensors (any float32), then the commands (within their ranges) or the path's errors and the
        lookahead points (any float32; the heading error in [-π, π]), then the last ``observe_actions`` actions
        (pairs in [-1, 1])."""
        big = OBSERVATION_BOUND
        if self.goal == "ride":
            low = [-big] * 4 + [self.speed_range[0], self.yaw_rate_range[0]]
            high = [big] * 4 + [self.speed_range[1], self.yaw_rate_range[1]]
        else:
            points = 2 * len(self.path.lookahead)
            low = [-big] * 5 + [-math.pi] + [-big] * points
            high = [big] * 5 + [math.pi] + [big] * points
        low += [-1.0] * (2 * self.observe_actions)
        high += [1.0] * (2 * self.observe_actions)
        return spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)

    @staticmethod
    def action_space() -> spaces.Box:
        """The left and the right wheel's torque, each as a fraction of its motor's ``max_torque``."""
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    # Starts and episodes ---------------------------------------------------------------------
    def validate_start(self, state, shape=(7,)) -> np.ndarray:
        """A start state from ``reset(options={"state": ...})`` as float64, or ValueError."""
        given = np.asarray(state) if not isinstance(state, (str, bytes)) else np.asarray(None)
        if given.dtype.kind not in "fiu" or given.shape != shape:
            raise ValueError(f"options['state'] must be real numbers of shape {shape} ({', '.join(STATE_NAMES)}), "
                             f"got {state!r}")
        array = given.astype(np.float64)
        if not np.all(np.isfinite(array)):
            raise ValueError(f"options['state'] must be finite, got {state!r}")
        if np.any(np.abs(array[..., 3]) > self.tilt_limit):
            raise ValueError(f"options['state'] must start inside |pitch| <= tilt_limit ({self.tilt_limit})")
        if np.any(np.abs(array[..., 4:]) > MAX_START_RATE):
            raise ValueError(f"options['state'] must have speeds and rates of at most {MAX_START_RATE:g}")
        return array

    @cached_property
    def _layout(self) -> tuple[int, int, int, int, int]:
        """Where an episode's uniforms go: the start (7), the commands' or the path's, then (where they are on,
        after the draws of the envs without them) the tilt bias, the machine, the first push; the total width."""
        task = sum(command.draws for command in self.commands) if self.goal == "ride" else self.path.draws
        bias_from = 7 + task
        machine_from = bias_from + (1 if self.tilt_bias > 0 else 0)
        push_from = machine_from + self.machine.draws
        return 7, bias_from, machine_from, push_from, push_from + (self.pushes.draws if self.pushes.enabled else 0)

    @cached_property
    def _imu(self) -> SensorModel:
        """The planar IMU whose bias the episodes draw (built once: its checks would cost every reset)."""
        return SensorModel(tilt_bias=self.tilt_bias)

    def sample_episodes(self, rng: np.random.Generator, count: int, start: np.ndarray | None = None,
                        build_paths: bool = True) -> TwoWheelEpisodes:
        """The draws of ``count`` new episodes, in one call and one layout that both envs share: per episode
        the start, then the speed's and the yaw rate's schedules, or the path, then the disturbances' that are on.
        A given ``start`` replaces the drawn one (the draws are the same). Without ``build_paths`` the paths are
        left to the caller (the compiled batch builds them), from the episodes' ``path_uniforms``."""
        start_width, bias_from, machine_from, push_from, width = self._layout
        uniforms = rng.random((count, width))
        if start is None:
            noise = np.asarray(self.reset_noise)
            start = -noise + 2.0 * noise * uniforms[:, :start_width]
        drawn = {}
        if self.tilt_bias > 0:  # the planar IMU's
            drawn["tilt_bias"] = self._imu.bias_from_uniforms(uniforms[:, bias_from])
        if self.machine.enabled:
            drawn["machine"] = self.machine.from_uniforms(uniforms[:, machine_from:push_from])
        if self.pushes.enabled:
            drawn["push"] = self.pushes.floor_from_uniforms(np.zeros(count, dtype=np.int64),
                                                            uniforms[:, push_from:width], self.dt)
        if self.goal == "path":
            path_uniforms = uniforms[:, start_width:bias_from]
            path = self.path.from_uniforms(path_uniforms, self.duration) if build_paths else None
            return TwoWheelEpisodes(start, path=path, path_uniforms=path_uniforms, **drawn)
        speed, yaw_rate = self.commands
        middle = start_width + speed.draws
        return TwoWheelEpisodes(start, speed.from_uniforms(uniforms[:, start_width:middle], self.dt),
                                yaw_rate.from_uniforms(uniforms[:, middle:bias_from], self.dt), **drawn)

    def machine_of(self, values) -> TwoWheelParams:
        """The machine of an episode whose drawn fields are ``values`` (one per ``param_ranges`` field)."""
        return self.machine.machine(self.params, values)

    def machine_array(self, count: int) -> np.ndarray:
        """The nominal machine repeated for ``count`` envs, shape (len(TWO_WHEEL_FIELDS), count)."""
        return np.repeat(np.array(dataclasses.astuple(self.params))[:, None], count, axis=1)
