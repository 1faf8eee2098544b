"""SegwayTurn-v0 and SegwayPath-v0: the two-wheeled Segway on a floor, ridden on commands or along a path."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from segway_gym.envs.core import commands
from segway_gym.envs.core.actions import validate_vector
from segway_gym.envs.core.backends import kernels
from segway_gym.envs.core.base import SimulatedEnv
from segway_gym.envs.core.contract import (
    OBSERVATION_BOUND,
    PARAMS_INFO,
    in_bounds,
    on_floats,
)
from segway_gym.envs.two_wheel import paths
from segway_gym.envs.two_wheel.step import ENERGY, REWARD, actuate, outcome, sense, step_info
from segway_gym.envs.two_wheel.task import TwoWheelTask, is_terminal
from segway_gym.sim import two_wheel
from segway_gym.sim.disturbances import push_at

TRAIL_LENGTH = 2000
"""Floor positions the rendering keeps of the machine's trail (20 s at the default dt)."""

_NO_DRAWS = np.zeros(0)

BACKENDS = ("python", "numba")
"""How :class:`TwoWheelEnv` steps: in Python floats, or by one compiled call (``backend``)."""


def _kernels():
    return kernels("segway_gym.envs.two_wheel.kernels")


def _step_kernel():
    return _kernels().step_one


def _machine_columns(machine: two_wheel.TwoWheelModel, max_torque: float) -> np.ndarray:
    """The compiled step's machine: the coefficients of ``machine`` (:func:`~segway_gym.sim.two_wheel.model` of
    floats) and the motor limit as one env's column."""
    return _kernels().model_column(machine, max_torque)[:, None]


class TwoWheelEnv(SimulatedEnv):
    """
    ## Description

    The Segway as it is built: a body (chassis and rider) on an axle with a wheel
    at each end, a motor between the body and each wheel, on a level floor. Both
    wheels roll without slipping, so the machine moves only along its heading,
    and it turns by the difference of its wheel torques. The physics is the
    two-wheeled model of the project's physics page (``docs/physics.md``, "The
    two-wheeled Segway"), derived by Kane's method and integrated with classic
    RK4 (:mod:`segway_gym.sim.two_wheel`); with equal torques and no yaw rate it
    is Segway-v0's planar model exactly. The model keeps both wheels on the floor
    (it does not roll over): a real machine would lift its inner wheel beyond a
    lateral acceleration of g·d/(2h), about 3.2 m/s² on the default machine,
    twice what the commands below ask for.

    Two tasks ride it (``goal``):

    * ``SegwayTurn-v0`` (``goal="ride"``): a rider asks for a forward speed v_cmd
      (uniform in ±1.5 m/s) and a yaw rate ψ̇_cmd (uniform in ±1 rad/s), as the
      lean and the handlebar give them; each changes every 2-4 s, apart from
      the other. Reach them and hold them, upright.
    * ``SegwayPath-v0`` (``goal="path"``): follow a path on the floor, a smooth
      road of bends (radius at least 2.5 m) drawn from the seed for each episode
      (:mod:`segway_gym.envs.two_wheel.paths`), at 1 m/s, staying on it and upright.
    * ``SegwayPathRobust-v0``: the same path on a real machine, SegwayRobust-v0's
      disturbances on two wheels: each episode's machine drawn (riders of 50-120 kg),
      a noisy, biased IMU and gyro, motors that lag 20 ms, act one step late and
      ripple, pushes on the body from any side every 5 s on average, and the last
      action observed (the arguments below; ``docs/physics.md``, "The robust
      two-wheeled machine").

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the left and the right wheel's torque, each as
    a fraction of its motor's ``params.max_torque`` (τ = a × max_torque, N·m).
    Positive torque drives its wheel forward and pushes the body back. Equal
    actions drive straight; a larger right torque turns left (counter-clockwise,
    ψ̇ > 0). Actions outside [-1, 1] are clipped; NaN, inf, strings and booleans
    raise ``ValueError`` and leave the state untouched.

    ## Observation Space

    ``Box(float32)``: what the machine measures (an IMU and the wheel encoders),
    then what the task needs.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | body pitch φ from the upright (+ leans forward) | -float32 max | float32 max | rad |
    | 1 | pitch rate φ̇ | -float32 max | float32 max | rad/s |
    | 2 | forward speed v of the axle's midpoint | -float32 max | float32 max | m/s |
    | 3 | yaw rate ψ̇ (+ counter-clockwise seen from above) | -float32 max | float32 max | rad/s |

    Riding (6 columns): then the commands in force for the next step.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 4 | commanded speed v_cmd | speed_range[0] | speed_range[1] | m/s |
    | 5 | commanded yaw rate ψ̇_cmd | yaw_rate_range[0] | yaw_rate_range[1] | rad/s |

    Path (6 + 2 × len(lookahead) columns, 14 by default): then the errors to the
    path at its nearest point, and the path ahead in the machine's own frame.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 4 | cross-track error (+ the machine is left of the path) | -float32 max | float32 max | m |
    | 5 | heading error, the machine's heading minus the path's | -π | π | rad |
    | 6 + 2k | the path point ``lookahead[k]`` m further on: how far ahead | -float32 max | float32 max | m |
    | 7 + 2k | the same point: how far to the left | -float32 max | float32 max | m |

    Then, with ``observe_actions`` = k, the last k actions, most recent first, each
    a (left, right) pair in [-1, 1]: what an agent needs to act through a delay.

    ## Rewards

    ``reward = alive_bonus - min(cost, max_cost)``, the planar tasks' shape, with
    the quadratic cost ``tilt_weight·φ² + tilt_rate_weight·φ̇² + speed_weight·(v - v_ref)²
    + yaw_rate_weight·(ψ̇ - ψ̇_cmd)² + cross_track_weight·e² + heading_weight·e_ψ²
    + torque_weight·(a_L² + a_R²)/2`` on the true state after the step: v_ref is
    the command (riding) or ``path_speed`` (path); the yaw-rate term counts when
    riding, the cross-track error e and heading error e_ψ on a path. With the
    defaults every step's reward lies in [0, 1].

    ``info`` holds the seven cost terms (``cost_tilt``, ``cost_tilt_rate``,
    ``cost_speed``, ``cost_yaw_rate``, ``cost_cross_track``, ``cost_heading``,
    ``cost_torque``), their sum ``cost``, the wheels' applied torques
    ``left_torque`` and ``right_torque`` (N·m) and the mechanical ``energy`` (J);
    riding, ``speed_command`` and ``yaw_rate_command``, the commands the step was
    scored against; on a path, ``progress``, the metres along the path reached;
    with pushes, ``push_force_x`` and ``push_force_y`` (N, the floor's axes) of
    the step. With ``param_ranges``, a reset's info has the episode's machine
    under ``params`` (a dict of its fields), which ``env.params`` also gives.

    ## Starting State

    The machine starts at the floor's origin heading along +x, with each state
    component (x, y, ψ, φ, v, ψ̇, φ̇) uniform in ±reset_noise (riding: ±0.1 on
    the last four; on a path also ±0.2 m of y, off the path, and ±0.1 rad of
    heading), drawn through ``self.np_random`` as are the commands and the path.
    ``reset(options={"state": [x, y, heading, pitch, speed, yaw_rate, pitch_rate]})``
    starts from an exact state instead.

    ## Episode End

    * Termination: |φ| > tilt_limit (the body falls; default 0.5 rad), or on a
      path |e| > path_limit (it has left the path; default 1 m), on the true state.
    * Truncation: ``gym.make`` adds ``TimeLimit`` at 1000 steps (10 s at the default dt).

    ## Arguments

    >>> import gymnasium as gym
    >>> import segway_gym
    >>> env = gym.make("SegwayPath-v0", path_speed=1.5)
    >>> env.observation_space.shape, env.action_space.shape
    ((14,), (2,))
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step([0.1, 0.1])
    >>> 0.0 <= reward <= 1.0 and not terminated
    True

    The task (:class:`~segway_gym.envs.two_wheel.task.TwoWheelTask` holds the defaults):

    * ``goal``: ``"ride"`` or ``"path"``.
    * ``params``: :class:`~segway_gym.sim.two_wheel.TwoWheelParams` or a dict of
      its fields (default: the planar default machine on two wheels 0.53 m apart).
    * ``dt`` (s, default 0.01), ``substeps`` (RK4 steps per step, default 1).
    * ``tilt_limit``: rad, |φ| beyond it terminates (default 0.5; at most π/2).
    * ``reset_noise``: one bound or seven (m, m, rad, rad, m/s, rad/s, rad/s).
    * ``alive_bonus`` (1.0), ``tilt_weight`` (10.0), ``tilt_rate_weight`` (0.1),
      ``speed_weight`` (1.0), ``yaw_rate_weight`` (0.5), ``cross_track_weight``
      (1.0), ``heading_weight`` (0.5), ``torque_weight`` (0.1), ``max_cost``
      (1.0): the reward (:class:`~segway_gym.envs.two_wheel.task.TwoWheelWeights`).
    * Riding: ``speed_range`` (m/s, default [-1.5, 1.5]), ``yaw_rate_range``
      (rad/s, [-1, 1]), ``command_hold`` (s, [2, 4]): each command's range and
      how long it holds.
    * Path (:class:`~segway_gym.envs.two_wheel.paths.PathModel`): ``path_speed`` (m/s, 1.0),
      ``max_curvature`` (1/m, 0.4), ``path_wavelength`` (m, [4, 16]: of the bends),
      ``path_spacing`` (m, 0.1: between the points kept), ``path_limit`` (m, 1.0),
      ``lookahead`` (m, [0.5, 1, 2, 3]: the points observed).

    The sensors' and the motors' disturbances, all off by default (as the planar
    envs' of the same names, :mod:`segway_gym.sim.disturbances`):

    * ``obs_noise``: standard deviation of Gaussian noise on each reading, every
      step: pitch, pitch rate, speed, yaw rate (rad, rad/s, m/s, rad/s; one
      number or four); the task's errors (commands, path) stay exact.
    * ``tilt_bias``: rad; each episode's constant IMU offset on the pitch reading
      is uniform in ±tilt_bias.
    * ``torque_noise``: N·m; standard deviation of Gaussian noise on each motor's
      command, every step, the two apart.
    * ``action_delay``: control steps between an action and the torques it commands.
    * ``motor_time_constant``: s; each motor's applied torque follows its command
      as a first-order lag, integrated exactly with the mechanics (default 0: at once).
    * ``observe_actions``: append the last k actions to the observation (above).

    And the machine's, also off by default (as the planar envs' of the same names):

    * ``param_ranges``: ``{field: [low, high]}`` of
      :class:`~segway_gym.sim.two_wheel.TwoWheelParams` fields; each episode's
      machine draws them uniformly, the rest are ``params``'. Both wheels draw one
      radius; ``wheel_radius_difference`` (m, signed: the left tyre's rolling radius
      less the right's) draws a left/right tyre mismatch, which tilts the axle and
      makes the machine drift (``docs/physics.md``, "A left/right tyre mismatch").
    * ``push_rate``: pushes per second on the body's centre of gravity (a Poisson
      process while none acts; default 0: none), each of magnitude uniform in
      ``push_force`` (N, default [50, 150]), in a horizontal direction uniform
      around the circle, lasting ``push_duration`` (s, default 0.2). Their
      generalised forces come by virtual work (``docs/physics.md``).

    And ``render_mode``: None, ``"human"`` or ``"rgb_array"``: a view of the floor
    from above with the path and the machine's trail, beside a side view of its
    pitch. Rendering needs ``pip install "segway-gym[render]"``.

    ``backend``: ``"python"`` (default) steps in plain Python floats; ``"numba"``
    runs the step's mechanics, path search, reward and observation as one compiled
    call (:func:`segway_gym.envs.two_wheel.kernels.step_one`, the same functions),
    several times faster, equal to the Python step to float round-off. It needs
    ``pip install "segway-gym[fast]"`` and compiles for 10-20 s on its first use
    on a machine (then it loads from numba's cache).

    Every argument is validated; a bad value raises ``ValueError`` naming it, an
    unknown name ``TypeError``.

    ## Version History

    * v0: Initial version: the two-wheeled model of ``docs/physics.md``, the
      perfect machine by default; the sensors', the motors' and the machine's
      disturbances as arguments, and ``SegwayPathRobust-v0`` with them on. (The
      first release of SegwayTurn-v0 and SegwayPath-v0 had no machine ranges,
      motor lag or pushes, and no tyre mismatch; their default episodes, and
      SegwayPathRobust-v0's, are unchanged.)
    """

    _task_class = TwoWheelTask
    _default_id = "SegwayTurn-v0"

    def __init__(self, render_mode: str | None = None, backend: str = "python", **task_kwargs: Any):
        super().__init__(render_mode, task_kwargs)
        task = self.task
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
        self._kernel = _step_kernel() if backend == "numba" else None
        self._machine = two_wheel.model(task.params)
        self._riding = task.goal == "ride"
        self._torques = (0.0, 0.0)  # the applied torques (N·m): the lagging motors' state
        self._push = (0, 0, 0.0, 0.0)  # the current or next push: start step, end step, force x, y (N)
        self._force = (0.0, 0.0)  # this step's push (N, floor axes)
        self._history = [(0.0, 0.0)] * task.history_length  # the last actions, most recent first
        self._tilt_bias = 0.0
        self._schedules = None  # riding: the speed's and the yaw rate's (starts, levels)
        self._references = (0.0, 0.0)  # riding: the commands in force for the next step
        self._command_change = math.inf  # riding: the next step at which a command changes
        self._path: np.ndarray | None = None  # (points, 3)
        self._path_rows: list | None = None  # the same as lists, which the Python step searches
        self._index = 0  # the nearest path point
        self._window = self._step_window = task.path.window(task.dt)  # where the next one is searched, about it
        self._path_points = task.path.points(task.duration)
        self._lookahead_steps = tuple(task.path.lookahead_steps.tolist())
        self._noisy_components = task.noisy_components  # a property of the task that computes them
        self._progress = 0.0
        self._trail: deque = deque(maxlen=TRAIL_LENGTH)
        self._pushes_on = task.pushes.enabled
        self._limits = (task.tilt_limit, task.path_limit)  # path_limit is a property that works it out
        if self._kernel is not None:  # what the compiled step reads: arrays and plain tuples unbox fastest
            self._machine_columns = _machine_columns(self._machine, task.params.max_torque)
            self._constants = _kernels().single_step_constants(task)
            self._lookahead_array, self._ahead = self._constants[2:]
            self._actions = np.zeros((task.history_length, 2, 1))  # the compiled step's history, as the batch's
            self._obs = np.zeros(self.observation_space.shape, dtype=np.float32)  # where it writes the observation
            self._noisy_array = np.array(self._noisy_components, dtype=np.int64)
        self._draw_counts = (2 if task.torque_noise > 0 else 0, len(self._noisy_components))
        self._draw_total = sum(self._draw_counts)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_kernel"] = None  # a compiled function; looked up again on unpickling
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._kernel = _step_kernel() if self.backend == "numba" else None

    # Read-only views -----------------------------------------------------------------
    @property
    def path(self) -> np.ndarray | None:
        """The episode's path (points, 3): x, y (m) and heading (rad) every ``path_spacing`` m; None riding."""
        return None if self._path is None else self._path.copy()

    # Gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        start = self._reset_start(seed, options)
        # The same draws, in the same order, as a batch of one (TwoWheelVectorEnv).
        episode = self.task.sample_episodes(self.np_random, 1, start, build_paths=self._kernel is None)
        self._state = tuple(episode.start[0].tolist())
        if self._riding:
            # As lists: commands.level_at bisects them, faster than numpy on one env's few levels.
            self._schedules = tuple((schedule[0][:, 0].tolist(), schedule[1][:, 0].tolist())
                                    for schedule in (episode.speed_command, episode.yaw_rate_command))
            self._references, self._command_change = self._commands_at(0)
        elif self._kernel is None:
            self._path = episode.path[0]
            self._path_rows = self._path.tolist()  # Python's loops index lists several times faster than arrays
            self._index, self._window = 0, (0, len(self._path))  # the first search: the whole path
        else:  # the compiled backend builds the path as the compiled batch does
            model = self.task.path
            built = np.zeros((1, self._path_points, 3))
            _kernels().build_path(built, np.ascontiguousarray(episode.path_uniforms), model.max_curvature,
                                  *model.path_wavelength, model.path_spacing)
            self._path = built[0]
            self._index, self._window = 0, (0, len(self._path))
        if episode.tilt_bias is not None:
            self._tilt_bias = float(episode.tilt_bias[0])
        if episode.machine is not None:
            self._params = self.task.machine_of(episode.machine[:, 0])
            self._machine = two_wheel.model(self._params)
            if self._kernel is not None:
                self._machine_columns = _machine_columns(self._machine, self._params.max_torque)
        if episode.push is not None:
            self._push = tuple(v[0].item() for v in episode.push)
        self._torques = self._force = (0.0, 0.0)
        self._history = [(0.0, 0.0)] * len(self._history)
        if self._kernel is not None:
            self._actions[:] = 0.0
        self._elapsed_steps = 0
        self._trail.clear()
        errors, extra = self._errors(self._state, self._references)
        self._window = self._step_window
        earned = outcome(self._state, *errors, 0.0, 0.0, self.task.weights, self._machine, math.cos, min)
        obs = self._observation(errors, extra, False, self._draws(reset=True))
        info = self._info(earned, self._references)
        if episode.machine is not None:
            info[PARAMS_INFO] = self._params.as_dict()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        self._require_reset("step")
        left_action, right_action = validate_vector(action, 2)  # validates before anything changes
        task = self.task
        # The push of this step, then the step's draws (the next push's among them where this one ends).
        force = self._force
        now = self._elapsed_steps
        if self._pushes_on:
            start, end, push_x, push_y = self._push
            self._force = force = (push_at(now, start, end, push_x), push_at(now, start, end, push_y))
            draws = self._draws() if now + 1 == end else self._standard_normals()
        else:
            draws = self._standard_normals()
        scored = self._references  # the commands this step is scored on; the observation shows the next step's
        if self._riding and now + 1 >= self._command_change:
            self._references, self._command_change = self._commands_at(now + 1)
        if self._kernel is None:
            history = self._history
            history.insert(0, (left_action, right_action))
            history.pop()
            torque_noise = draws[:2].tolist() if self._draw_counts[0] else (0.0, 0.0)
            state, left, right, errors, extra, earned = self._advance(
                *history[task.action_delay], self._params.max_torque, torque_noise, force, left_action, right_action,
                scored)
            terminated = bool(is_terminal(state[3], errors[2], *self._limits))
        else:
            state, left, right, self._index, progress, earned, terminated = self._kernel(
                self._state, *self._torques, left_action, right_action, draws, self._noisy_array, *force, scored,
                self._references, self._path, self._index, self._actions, self._tilt_bias, self._machine_columns,
                self._obs, *self._constants)
            if self._path is not None:
                self._progress = progress
            extra = errors = None  # the kernel wrote the observation
        self._state, self._torques = state, (left, right)
        self._elapsed_steps += 1
        obs = self._observation(errors, extra, terminated, draws) if self._kernel is None else self._obs.copy()
        info = self._info(earned, scored)
        if terminated and not math.isfinite(earned[ENERGY]):
            self._warn_diverged_once()
        if self.render_mode is not None:
            self._trail.append(state[:2])
            if self.render_mode == "human":
                self.render()
        return obs, earned[REWARD], terminated, False, info

    def _standard_normals(self) -> np.ndarray:
        """A step's standard normal draws where no push is drawn among them: each wheel's torque noise (where it
        is on), then one per noisy reading, in one generator call."""
        count = self._draw_total
        return self.np_random.standard_normal(count) if count else _NO_DRAWS

    def _draws(self, reset: bool = False) -> np.ndarray:
        """The draws of a step as the current push ends, in the batch's order: each wheel's torque noise (where
        it is on), the next push (put in place here), then one per noisy reading; at a ``reset`` only the
        readings'."""
        torque, readings = self._draw_counts
        rng = self.np_random
        if reset:
            return rng.standard_normal(readings) if readings else _NO_DRAWS
        first = rng.standard_normal(torque)
        end = np.array([self._push[1]])
        self._push = tuple(v[0].item() for v in self.task.pushes.floor_schedule(rng, end, self.task.dt))
        return np.concatenate([first, rng.standard_normal(readings)])

    def _advance(self, left_command, right_command, max_torque, noise, force, left_action, right_action, scored):
        """The Python step's mechanics, task errors and earnings: ``(state, left torque, right torque, errors,
        lookahead points, earned)``, what the compiled backend's one call returns."""
        task = self.task
        moving = (self._torques[0], self._torques[1], left_command, right_command, max_torque, *noise,
                  task.torque_noise, *force, task.motor_time_constant, task.dt, task.substeps, self._machine)
        state, left, right = on_floats(actuate, (self._state, *moving), (math.sin, math.cos, min, max),
                                       (np.sin, np.cos, min, max))
        errors, extra = self._errors(state, scored)
        earned = on_floats(outcome, (state, *errors, left_action, right_action, task.weights, self._machine),
                           (math.cos, min), (np.cos, min))
        return state, left, right, errors, extra, earned

    # The task ------------------------------------------------------------------------
    def _commands_at(self, step: int):
        """Riding: the commands in force at ``step`` and the step at which the next one begins."""
        references = tuple(float(commands.level_at(step, *schedule)) for schedule in self._schedules)
        return references, min(commands.next_start(step, starts) for starts, _ in self._schedules)

    def _errors(self, state, scored):
        """``((speed error, yaw-rate error, cross-track, heading error), lookahead points)`` of ``state``, riding
        on the commands ``scored``."""
        if self._riding:
            return (state[4] - scored[0], state[5] - scored[1], 0.0, 0.0), ()
        model = self.task.path
        if self._kernel is not None:  # a new episode's search of its whole path (a step searches in step_one)
            self._index, cross, heading, self._progress = _kernels().search_path(
                self._path, self._index, *state[:3], *self._window, self._lookahead_array, model.path_spacing,
                self._ahead)
            return (state[4] - model.path_speed, 0.0, cross, heading), self._ahead.tolist()
        try:
            ahead = [0.0] * (2 * len(model.lookahead))
            self._index, cross, heading, self._progress = paths.follow_into(
                self._path_rows, self._index, *state[:3], *self._window, self._lookahead_steps, model.path_spacing,
                ahead)
        except (ValueError, OverflowError):  # math.cos(inf) of a diverged state: the batch's NaN errors
            with np.errstate(all="ignore"):
                cross, heading, progress, ahead = paths.errors(self._path[None], np.array([self._index]),
                                                               *state[:3], self.task.path)
            cross, heading, self._progress, ahead = float(cross[0]), float(heading[0]), float(progress[0]), ahead[0]
        return (state[4] - self.task.path.path_speed, 0.0, cross, heading), ahead

    def _observation(self, errors, extra, terminated: bool, draws: np.ndarray) -> np.ndarray:
        """The observation of the Python step and of a reset, the readings' noise the last of ``draws``."""
        task = self.task
        noise = [0.0, 0.0, 0.0, 0.0]
        noisy = self._noisy_components
        if noisy:  # only the readings that have noise are drawn, as in the batch
            for k, draw in zip(noisy, draws[len(draws) - len(noisy):].tolist(), strict=True):
                noise[k] = draw
        shown = self._references if self._riding else (errors[2], errors[3], *extra)
        values = [*sense(self._state, self._tilt_bias, noise, task.obs_noise), *shown]
        for pair in self._history[:task.observe_actions]:  # all zero at a reset, for either backend
            values += pair
        if terminated:
            values = [in_bounds(float(v), OBSERVATION_BOUND) for v in values]
            if not self._riding:
                values[5] = in_bounds(values[5], math.pi)
        return np.array(values, dtype=np.float32)

    def _info(self, earned, scored) -> dict[str, float]:
        info = step_info(earned, *self._torques, self._force if self._pushes_on else None)
        if self._riding:
            info["speed_command"], info["yaw_rate_command"] = scored
        else:
            info["progress"] = self._progress
        return info

    # Rendering -----------------------------------------------------------------------
    def _new_renderer(self):
        from segway_gym.envs.two_wheel.rendering import TwoWheelRenderer

        return TwoWheelRenderer(self.task.params, self.metadata["render_fps"], caption=self._env_id())

    def _draw(self, renderer) -> None:
        renderer.draw(self._state, self._torques, self._elapsed_steps * self.task.dt, trail=self._trail,
                      path=self._path, commands=self._references if self._riding else None, push=self._force)

    def _env_id(self) -> str:
        return self.spec.id if self.spec is not None else ("SegwayTurn-v0" if self._riding else "SegwayPath-v0")
