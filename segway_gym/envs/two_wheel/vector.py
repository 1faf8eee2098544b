"""TwoWheelVectorEnv: many two-wheeled Segways stepped at once with the single env's step sequence."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from segway_gym.envs.core import commands
from segway_gym.envs.core.actions import validate_batch
from segway_gym.envs.core.backends import kernels
from segway_gym.envs.core.base import RENDERED_ENVS, SimulatedBatch
from segway_gym.envs.core.contract import (
    MAX_EPISODE_STEPS,
    OBSERVATION_BOUND,
    PARAMS_INFO,
    in_bounds,
)
from segway_gym.envs.two_wheel import paths
from segway_gym.envs.two_wheel.step import ENERGY, REWARD, actuate, outcome, sense, step_info
from segway_gym.envs.two_wheel.task import TwoWheelTask, is_terminal
from segway_gym.sim import two_wheel
from segway_gym.sim.disturbances import push_at
from segway_gym.sim.two_wheel import TWO_WHEEL_FIELDS, TwoWheelParamsTuple


def _kernels():
    return kernels("segway_gym.envs.two_wheel.kernels")


# What the compiled pass gets where no env restarts and no path is new: empty arrays rather than None, so that a
# reset and a step of one task run one compiled variant of the kernel.
_NO_RESTART = np.empty(0, dtype=np.int64)
_NO_PATHS = np.empty((0, 0))


class TwoWheelVectorEnv(SimulatedBatch):
    """A batch of :class:`~segway_gym.envs.TwoWheelEnv` in numpy arrays, as ``gym.make_vec`` builds it.

    The same task, spaces, draws and step sequence as the single env
    (:mod:`segway_gym.envs.two_wheel.step`, on arrays), so a batch of one gives
    the single env's episodes (to float rounding, 1e-12). One generator serves
    the batch; envs that end restart on the next step (``AutoresetMode.NEXT_STEP``,
    their action then ignored), with new draws. ``info`` is a dict of arrays
    with the single env's keys.

    * ``backend``: ``"numpy"`` runs the step sequence on arrays; ``"numba"``
      runs the same functions compiled, in parallel over the cores, in two calls
      a step (the motors and the mechanics; then the new episodes' paths, the
      task's errors, the reward and the observation), with the draws in between
      (:mod:`segway_gym.envs.two_wheel.kernels`, needs ``segway-gym[fast]``);
      ``"auto"`` (default) takes numba when it is installed and ``num_envs >= 256``.
      Both give the same numbers, to 1e-12 (numba's sine is
      :mod:`segway_gym.sim.trig`'s, within 2 ulp of numpy's).
    * ``num_threads``: the numba backend's threads, ``"auto"`` (default: chosen
      step by step from measured times, :mod:`segway_gym.envs.core.threads`) or a fixed count.

    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import segway_gym
    >>> envs = gym.make_vec("SegwayTurn-v0", num_envs=3)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape                  # pitch, pitch rate, speed, yaw rate and the two commands
    (3, 6)
    >>> obs, reward, terminated, truncated, info = envs.step(np.zeros((3, 2)))
    >>> info["left_torque"].tolist()
    [0.0, 0.0, 0.0]
    """

    _task_class = TwoWheelTask
    _machine_fields = TWO_WHEEL_FIELDS
    _state_size = len(two_wheel.STATE_NAMES)

    def __init__(self, num_envs: int = 1, max_episode_steps: int = MAX_EPISODE_STEPS,
                 render_mode: str | None = None, backend: str = "auto", num_threads: int | str = "auto",
                 **task_kwargs: Any):
        super().__init__(num_envs, max_episode_steps, render_mode, backend, num_threads, task_kwargs)
        task = self.task
        self._riding = task.goal == "ride"
        n = self.num_envs
        self._nominal = TwoWheelParamsTuple(*(float(v) for v in self._machine_table[:, 0]))  # the kernels' shared one
        # The kernels' drawn machines: each env's model coefficients (kernels.model_columns).
        compiled_machines = self._threads is not None and task.machine.enabled
        self._models = _kernels().model_columns(self._machine_table) if compiled_machines else None
        self._weights = task.weights.as_tuple()
        self._machine = two_wheel.model(task.params)  # arrays per env once param_ranges draws the machines
        self._max_torque = task.params.max_torque
        self._torques = np.zeros((2, n))  # the applied torques (N·m): the lagging motors' state
        self._push = (np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n))
        self._force = np.zeros((2, n))  # this step's push on each env (N, floor axes)
        self._history = np.zeros((task.history_length, 2, n))  # the last actions, most recent first
        self._tilt_bias = np.zeros(n)
        # This step's standard normal draws, a row per wheel or reading: the compiled loops read them env by env,
        # and rows of (n, 2) would interleave the two wheels, which kept the robust mechanics loop 4x slower.
        self._torque_noise = np.zeros((2, n))
        self._sensor_noise = np.zeros((4, n))
        if self._riding:
            segments = task.commands[0].segments, task.commands[1].segments
            self._schedules = tuple((np.zeros((k, n), dtype=np.int64), np.zeros((k, n))) for k in segments)
            self._path = None
        else:
            self._schedules = None
            self._path = np.zeros((n, task.path.points(task.duration), 3))
        self._references = np.zeros((2, n))  # the commands shown (riding)
        self._scored = np.zeros((2, n))  # the commands each step is scored against
        self._command_change = np.zeros(n, dtype=np.int64)  # riding: the next step a command of each env changes
        self._index = np.zeros(n, dtype=np.int64)  # each env's nearest path point (-1: a new episode's, unknown)
        self._window = task.path.window(task.dt)
        self._ahead = np.zeros((n, 2 * len(task.path.lookahead)))  # the compiled pass's lookahead points
        self._new_paths = None  # (envs, uniforms) of the paths the compiled pass builds next
        self._lookahead_steps = task.path.lookahead_steps
        self._trails: list[list] = [[] for _ in range(min(n, RENDERED_ENVS))]

    @property
    def paths(self) -> np.ndarray | None:
        """Each env's path of its episode (num_envs, points, 3): x, y (m), heading (rad); None riding."""
        return None if self._path is None else self._path.copy()

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        mask, _, start = self._reset_envs(seed, options)
        index = np.flatnonzero(mask)
        self._begin_episodes(index, start)
        if self._threads is not None:
            obs, _, _, info = self._observe_compiled(np.zeros((2, self.num_envs)), index, None)
        else:
            obs, _, _, info = self._observe(np.zeros((2, self.num_envs)))
        if self.task.machine.enabled:
            info[PARAMS_INFO] = self.machines
        return obs, info

    def _begin_episodes(self, index: np.ndarray, start: np.ndarray | None) -> None:
        """New episodes for the envs of ``index``, from the task's draws (starts drawn unless given)."""
        compiled = self._threads is not None
        episodes = self.task.sample_episodes(self.np_random, len(index), start, build_paths=not compiled)
        self._state[:, index] = episodes.start.T
        self._torques[:, index] = 0.0
        self._force[:, index] = 0.0
        self._history[:, :, index] = 0.0
        if episodes.tilt_bias is not None:
            self._tilt_bias[index] = episodes.tilt_bias
        if episodes.machine is not None:
            self._machine_table[np.ix_(self._machine_rows, index)] = episodes.machine
            if compiled:  # each env's model coefficients, once per episode
                self._models[:, index] = _kernels().model_columns(self._machine_table[:, index])
            else:
                self._machine = two_wheel.model(TwoWheelParamsTuple(*self._machine_table))
            self._max_torque = self._machine_table[TWO_WHEEL_FIELDS.index("max_torque")]
        if episodes.push is not None:
            for array, values in zip(self._push, episodes.push, strict=True):
                array[index] = values
        self._steps[index] = 0
        self._prev_done[index] = False
        if self._riding:
            for k, schedule in enumerate((episodes.speed_command, episodes.yaw_rate_command)):
                for array, values in zip(self._schedules[k], schedule, strict=True):
                    array[:, index] = values
                self._references[k, index] = self._scored[k, index] = schedule[1][0]
            self._command_change[index] = np.minimum(commands.next_start(0, episodes.speed_command[0]),
                                                     commands.next_start(0, episodes.yaw_rate_command[0]))
        else:
            if compiled:
                self._new_paths = index, episodes.path_uniforms
            else:
                self._path[index] = episodes.path
            self._index[index] = -1  # the next search is over the whole path (see _observe)
        for i in index[index < len(self._trails)]:
            self._trails[i] = []

    def step(self, actions):
        self._require_reset("step")
        a = validate_batch(actions, self.num_envs, size=2).T  # (2, n), validated before anything changes
        task = self.task
        # The envs that ended last step restart now (NEXT_STEP autoreset): their actions are ignored.
        index = self._restarting()
        history = self._history
        history[1:] = history[:-1]
        history[0] = a
        # The step's draws, in the single env's order: the torque noise (of the envs that go on), the next pushes,
        # new episodes, then the sensors' noise.
        if task.torque_noise > 0:
            rows = np.arange(self.num_envs) if index is None else np.flatnonzero(~self._prev_done)
            self._torque_noise[:, rows] = self.np_random.standard_normal((len(rows), 2)).T
        next_pushes = None
        if task.pushes.enabled:
            start, end, push_x, push_y = self._push
            self._force[0], self._force[1] = push_at(self._steps, start, end, push_x), push_at(self._steps, start,
                                                                                                end, push_y)
            ended = self._steps + 1 == end
            if index is not None:
                ended[index] = False
            if ended.any():  # drawn now, put in place once this step's push has acted
                next_pushes = ended, task.pushes.floor_schedule(self.np_random, end[ended], task.dt)
        commanded = history[task.action_delay]
        if self._threads is not None:
            self._threads.begin()
            lag = task.motor_time_constant > 0
            with self._threads.timed():  # in place; the same step as the numpy branch's, compiled
                _kernels().mechanics(self._state, self._torques, commanded,
                                     self._models, self._nominal,
                                     self._torque_noise if task.torque_noise > 0 else None, task.torque_noise,
                                     self._force if task.pushes.enabled else None,
                                     task.motor_time_constant if lag else None, task.dt, task.substeps)
        else:
            push = (self._force[0], self._force[1]) if task.pushes.enabled else (0.0, 0.0)  # no array work without
            with np.errstate(all="ignore"):
                moved, left, right = actuate(tuple(self._state), self._torques[0], self._torques[1], commanded[0],
                                             commanded[1], self._max_torque, self._torque_noise[0],
                                             self._torque_noise[1], task.torque_noise, *push,
                                             task.motor_time_constant, task.dt, task.substeps, self._machine,
                                             np.sin, np.cos, np.minimum, np.maximum)
            self._state[:] = moved
            self._torques[0], self._torques[1] = left, right
        if next_pushes is not None:
            ended, values = next_pushes
            for array, value in zip(self._push, values, strict=True):
                array[ended] = value
        self._steps += 1
        if self._riding:
            self._scored[:] = self._references
            changing = np.flatnonzero(self._steps >= self._command_change)  # only where a command changes now
            if len(changing):
                steps = self._steps[changing]
                starts = [self._schedules[k][0][:, changing] for k in range(2)]
                for k in range(2):
                    self._references[k, changing] = commands.level_at(steps, starts[k],
                                                                      self._schedules[k][1][:, changing])
                self._command_change[changing] = np.minimum(commands.next_start(steps, starts[0]),
                                                            commands.next_start(steps, starts[1]))
        if index is not None:
            self._begin_episodes(index, None)
            a[:, index] = 0.0
        if self._threads is not None:  # the torques that acted, unless the lagging motors' pass wrote them
            obs, reward, terminated, info = self._observe_compiled(a, _NO_RESTART if index is None else index,
                                                                   None if lag else commanded)
        else:
            obs, reward, terminated, info = self._observe(a)
        if self._threads is not None:
            self._threads.end()  # learns from the compiled passes' time
        truncated = self._end_step(reward, terminated, index)
        if self.render_mode is not None:
            for i, trail in enumerate(self._trails):
                trail.append((self._state[0, i], self._state[1, i]))
        return obs, reward, terminated, truncated, info

    def _observe(self, a: np.ndarray):
        """(obs, reward, terminated, info) of the current states under the clipped actions ``a`` (2, n)."""
        task, n = self.task, self.num_envs
        state = tuple(self._state)
        progress = None
        with np.errstate(all="ignore"):
            if self._riding:
                errors = (state[4] - self._scored[0], state[5] - self._scored[1], np.zeros(n), np.zeros(n))
                shown = self._references.T
            else:
                new = self._index < 0
                if new.any():  # new episodes: the nearest point of the whole path
                    self._index[new] = paths.nearest(self._path[new], np.zeros(new.sum(), dtype=np.int64),
                                                     state[0][new], state[1][new], (0, self._path.shape[1]))
                self._index = paths.nearest(self._path, self._index, state[0], state[1], self._window)
                cross, heading, progress, ahead = paths.errors(self._path, self._index, state[0], state[1], state[2],
                                                               task.path)
            if not self._riding:
                errors = (state[4] - task.path.path_speed, np.zeros(n), cross, heading)
                shown = np.column_stack([cross, heading, ahead])
            earned = outcome(state, *errors, a[0], a[1], task.weights, self._machine, np.cos, np.fmin)
        terminated = is_terminal(state[3], errors[2], task.tilt_limit, task.path_limit)
        if task.noisy_components:
            columns = list(task.noisy_components)
            self._sensor_noise[columns] = self.np_random.standard_normal((n, len(columns))).T
        sensors = sense(state, self._tilt_bias, self._sensor_noise, task.obs_noise)
        actions = self._history[:task.observe_actions].transpose(2, 0, 1).reshape(n, -1)
        obs = np.empty((n, 4 + shown.shape[1] + actions.shape[1]), dtype=np.float32)
        values = np.column_stack([*sensors, shown, actions])
        if terminated.any():  # the few envs that ended: their values clipped into the space, NaN read as 0
            values[terminated] = [[in_bounds(v, OBSERVATION_BOUND) for v in row] for row in values[terminated].tolist()]
            if not self._riding:
                values[terminated, 5] = [in_bounds(v, np.pi) for v in values[terminated, 5].tolist()]
        obs[:] = values
        return obs, earned[REWARD], terminated, self._info(earned, progress)

    def _observe_compiled(self, a: np.ndarray, restart: np.ndarray, commanded: np.ndarray | None):
        """:meth:`_observe` in one compiled pass (:func:`segway_gym.envs.two_wheel.kernels.observe`), which also
        builds the paths of the new episodes of ``restart`` (an index array) and, given the ``commanded`` actions,
        writes the torques of a step without motor lag."""
        task, n = self.task, self.num_envs
        a = np.ascontiguousarray(a)  # a step's actions come transposed: one layout, one compiled variant
        if task.noisy_components:  # drawn where the numpy backend draws them: after the new episodes'
            columns = list(task.noisy_components)
            self._sensor_noise[columns] = self.np_random.standard_normal((n, len(columns))).T
        obs = np.empty((n, self.single_observation_space.shape[0]), dtype=np.float32)
        terms, reward, energy = np.empty((REWARD, n)), np.empty(n), np.empty(n)  # the terms and their sum
        terminated = np.empty(n, dtype=bool)
        progress = None if self._riding else np.empty(n)
        new_paths, self._new_paths = self._new_paths, None
        path = task.path
        with np.errstate(all="ignore"), self._threads.timed():
            _kernels().observe(
                self._state, a, self._models, self._nominal, self._weights,
                task.tilt_limit, task.path_limit, self._scored if self._riding else None,
                self._references if self._riding else None, None if self._riding else self._path,
                self._index, restart, _NO_PATHS if new_paths is None else np.ascontiguousarray(new_paths[1]),
                (path.max_curvature, *path.path_wavelength), self._window, self._lookahead_steps, path.path_spacing,
                path.path_speed, self._ahead, a if commanded is None else commanded, commanded is not None,
                self._torque_noise if task.torque_noise > 0 else None,
                task.torque_noise, self._torques, self._tilt_bias if task.tilt_bias > 0 else None,
                self._sensor_noise if task.noisy_components else None, tuple(task.obs_noise), self._history,
                task.observe_actions, obs, terms, reward, energy, terminated, progress)
        return obs, reward, terminated, self._info((*terms, reward, energy), progress)

    def _info(self, earned, progress) -> dict:
        """The step's info from :func:`~segway_gym.envs.two_wheel.step.outcome`'s ten values ``earned`` (and the
        path's ``progress``), warning once if a state diverged."""
        task = self.task
        if not np.isfinite(earned[ENERGY]).all():
            self._warn_diverged_once()
        info = step_info(earned, self._torques[0].copy(), self._torques[1].copy(),
                         (self._force[0].copy(), self._force[1].copy()) if task.pushes.enabled else None)
        if self._riding:
            info["speed_command"], info["yaw_rate_command"] = self._scored[0].copy(), self._scored[1].copy()
        else:
            info["progress"] = progress
        return info

    def _new_renderer(self, alone: bool):
        from segway_gym.envs.two_wheel.rendering import TwoWheelRenderer

        return TwoWheelRenderer(self.task.params, self.metadata["render_fps"], *((800, 400) if alone else (400, 200)))

    def _draw_env(self, renderer, i: int) -> None:
        renderer.draw(self._state[:, i], self._torques[:, i], self._steps[i] * self.task.dt, trail=self._trails[i],
                      path=None if self._path is None else self._path[i],
                      commands=self._references[:, i] if self._riding else None, push=self._force[:, i])
