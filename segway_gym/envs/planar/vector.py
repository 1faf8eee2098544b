"""SegwayVectorEnv: many Segways stepped at once with the same physics and disturbance functions."""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import nullcontext
from functools import partial
from typing import Any

import numpy as np

from segway_gym.envs.core import commands
from segway_gym.envs.core.actions import validate_batch
from segway_gym.envs.core.backends import kernels
from segway_gym.envs.core.base import SimulatedBatch
from segway_gym.envs.core.contract import (
    MAX_EPISODE_STEPS,
    OBSERVATION_BOUND,
    PARAMS_INFO,
    in_bounds,
)
from segway_gym.envs.planar.step import COST, actuate, held, lagged, outcome, step_info
from segway_gym.envs.planar.task import STATE_NAMES, SegwayTask, is_terminal
from segway_gym.sim import disturbances, physics
from segway_gym.sim.params import PARAM_FIELDS, ParamsTuple


def _kernels():
    return kernels("segway_gym.envs.planar.kernels")


_NO_RESTART = (np.empty(0, dtype=np.int64), np.empty((4, 0)))
"""The compiled step's ``restart`` and ``starts`` when no env restarts."""


class SegwayVectorEnv(SimulatedBatch):
    """``num_envs`` independent Segway environments in one numpy batch.

    Each env is the MDP of :class:`~segway_gym.envs.SegwayEnv`, built from the
    same keyword arguments (``**task_kwargs``: see that class's Arguments, which
    are also the disturbance models') and stepped by the same functions of
    :mod:`segway_gym.sim.physics` and :mod:`segway_gym.sim.disturbances` (here on
    arrays), so env i follows a single ``SegwayEnv`` to float round-off given the
    same start, the same actions and the same random draws.

    * Autoreset: ``AutoresetMode.NEXT_STEP``, as ``CartPoleVectorEnv``: the
      step after an env terminates or truncates resets it (its action is
      ignored, reward 0, both flags False) and returns its new start.
      ``reset(options={"reset_mask": mask})`` resets only the masked envs.
    * Truncation: per env, after ``max_episode_steps`` steps (default 1000).
    * ``reset(options={"state": array of shape (num_envs, 4)})`` sets exact starts.
    * ``info``: the same keys as the single env, each an array over the envs.
      With machine randomisation, a reset's ``info["params"]`` holds the machine
      of every env it reset (``info["_params"]`` masks them); after an autoreset,
      ``machines`` has the new ones.
    * Randomness: one generator for the batch (``reset(seed=...)``); every
      env's machine, biases, noise and pushes are drawn from it in a fixed order.
    * Actions of shape (num_envs, 1) or (num_envs,); clipped to [-1, 1]; a
      wrong shape, a non-number, NaN or inf raises ``ValueError`` and changes no env.

    * ``backend``: ``"numpy"`` evaluates the functions on arrays; ``"numba"``
      runs the same functions compiled, in parallel over the cores
      (:mod:`segway_gym.envs.planar.kernels`, needs ``segway-gym[fast]``); ``"auto"``
      (default) takes numba when it is installed and ``num_envs >= 256``,
      where it pays for its import (~0.5 s). Both give the same numbers (to 1e-12), with one
      exception: a state that has already diverged past 1.6e6 rad of tilt (which only an extreme
      machine or dt reaches; the episode has ended), where numba's branch-free sine is no longer
      exact (:mod:`segway_gym.sim.trig`): both backends end the episode with the worst reward and
      warn, but the non-finite or huge numbers of the next state differ.
    * ``num_threads``: the numba backend's threads, ``"auto"`` (default: chosen
      step by step from measured times, so that a busy neighbour core moves it
      to one thread and a quiet machine back to all; :mod:`segway_gym.envs.core.threads`)
      or a fixed count.

    Made by ``gym.make_vec("Segway-v0", num_envs=N, vectorization_mode="vector_entry_point")``.

    >>> env = SegwayVectorEnv(num_envs=3, action_delay=1, observe_actions=1)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape                          # x, phi, x_dot, phi_dot and the last action
    (3, 5)
    >>> obs, reward, terminated, truncated, info = env.step(np.full((3, 1), 0.5))
    >>> obs[:, 4].tolist(), info["torque"].tolist()   # the action is seen at once, applied a step later
    ([0.5, 0.5, 0.5], [0.0, 0.0, 0.0])
    """

    _task_class = SegwayTask
    _machine_fields = PARAM_FIELDS
    _state_size = len(STATE_NAMES)

    def __init__(self, num_envs: int = 1, max_episode_steps: int = MAX_EPISODE_STEPS,
                 render_mode: str | None = None, backend: str = "auto", num_threads: int | str = "auto",
                 **task_kwargs: Any):
        super().__init__(num_envs, max_episode_steps, render_mode, backend, num_threads, task_kwargs)
        # A diverging state overflows quietly in numba; numpy's warnings are silenced to match, and the
        # divergence warning says it once.
        self._quiet = partial(np.errstate, over="ignore", invalid="ignore") if self.backend == "numpy" else nullcontext
        self._weights_tuple = self.task.weights.as_tuple()
        self._nominal_machine = (physics.model(self.task.params), self.task.params.max_torque)
        # Whether the numba kernel writes the torque: only where it is more than command × max_torque.
        actuator = self.task.actuator
        self._torque_in_kernel = (self.task.machine.enabled or actuator.motor_time_constant > 0
                                  or actuator.torque_noise > 0)
        self._move = lagged if actuator.motor_time_constant > 0 else held

        n, task = self.num_envs, self.task
        self._torque = np.zeros(n)  # the applied torque (N·m): the motor lag's state
        self._history = np.zeros((task.history_length, n))  # the last actions, most recent first
        self._tilt_bias = np.zeros(n)
        self._push = (np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros(n))  # start, end, force
        self._force = np.zeros(n)  # this step's push on each env (N)
        self._torque_noise = np.zeros((n, 1))  # this step's standard normal draws
        self._one_column = np.zeros(1, dtype=np.int64)
        self._noisy_components = np.array(task.sensor.noisy_components, dtype=np.int64)
        self._obs_noise = np.zeros((n, 4))
        segments = task.commands.segments if task.commands.enabled else 1
        # The command schedules (starts, levels), (segments, n); the reference each env's observation shows,
        # and the one its step is scored against (the command in force during the step).
        self._schedule = (np.zeros((segments, n), dtype=np.int64), np.zeros((segments, n)))
        self._reference = np.zeros(n)
        self._scored_reference = np.zeros(n)

    def set_sensor(self, obs_noise=None, tilt_bias=None) -> None:
        """Change the sensor noise levels or the tilt bias range from the next step (noise) or episode
        (bias) on: a curriculum's step (:meth:`SegwayTask.with_sensor` says what may change)."""
        self.task = self.task.with_sensor(obs_noise, tilt_bias)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        mask, partial, start = self._reset_envs(seed, options)
        index = np.flatnonzero(mask)
        self._restart(index, self._begin_episodes(index, start))
        self._scored_reference[:] = self._reference
        obs, _, _, info = self._observe(np.zeros(self.num_envs), only=partial, new_episodes=mask)
        return obs, info

    def _begin_episodes(self, index: np.ndarray, start: np.ndarray | None) -> np.ndarray:
        """New episodes for the envs of ``index`` (integers: faster than a mask for the few envs of an
        autoreset), from the task's draws (starts drawn unless given). Puts in place what the physics
        does not write (machines, biases, pushes) and returns the starts (4, len(index)) for
        :meth:`_restart` (or the numba step kernel, which does the same after its physics pass)."""
        episodes = self.task.sample_episodes(self.np_random, len(index), start)
        if episodes.machine is not None:
            self._machine_table[np.ix_(self._machine_rows, index)] = episodes.machine
        if episodes.tilt_bias is not None:
            self._tilt_bias[index] = episodes.tilt_bias
        if episodes.push is not None:
            for array, values in zip(self._push, episodes.push, strict=True):
                array[index] = values
        if episodes.command is not None:
            for array, values in zip(self._schedule, episodes.command, strict=True):
                array[:, index] = values
            self._reference[index] = self._scored_reference[index] = episodes.command[1][0]
        self._prev_done[index] = False
        return np.ascontiguousarray(episodes.start.T)

    def _restart(self, index: np.ndarray, starts: np.ndarray) -> None:
        """Put the envs of ``index`` at their new episodes' ``starts``: what the physics writes, reset."""
        self._state[:, index] = starts
        self._torque[index] = 0.0
        self._history[:, index] = 0.0
        self._steps[index] = 0
        self._force[index] = 0.0

    def step(self, actions):
        self._require_reset("step")
        a = validate_batch(actions, self.num_envs)
        task, rng = self.task, self.np_random
        # The envs that ended last step restart now (NEXT_STEP autoreset): their actions are ignored.
        index = self._restarting()
        # The step's draws, in the batch's one order: torque noise, the next pushes, new episodes, sensor noise.
        if task.actuator.torque_noise > 0:
            self._draw_normals(self._torque_noise, self._one_column, None if index is None else ~self._prev_done)
        next_pushes = None
        if task.pushes.enabled:
            upcoming = self._steps + 1
            ended = upcoming == self._push[1]
            if index is not None:
                ended[index] = False
            if ended.any():  # drawn now, put in place once this step's push has acted
                next_pushes = ended, task.pushes.schedule(rng, upcoming[ended], task.dt)
        if task.commands.enabled:  # the step is scored against the command in force; the next one is shown
            self._scored_reference[:] = self._reference
            self._reference[:] = commands.next_reference(self._reference, self._steps + 1, self._schedule,
                                                         task.commands.max_change(task.dt), np.minimum, np.maximum)
        if self._threads is not None:
            self._threads.begin()
        numba = self.backend == "numba"
        truncated = np.empty(self.num_envs, dtype=bool) if numba else None
        if not numba:
            with self._quiet():
                self._advance(a)
            self._steps += 1
        restart = None
        if index is not None:
            restart = index, self._begin_episodes(index, None)
            a[index] = 0.0
            if not numba:
                self._restart(*restart)
        with self._quiet():
            # The numba backend advances the envs in the same compiled call, then restarts the ``restart`` ones.
            # It also counts the steps and writes ``truncated`` and ``_prev_done``.
            obs, reward, terminated, info = self._observe(a, advance=numba, restart=restart, truncated=truncated)
        if self._threads is not None:
            self._threads.end()
        if next_pushes is not None:
            ended, values = next_pushes
            for array, value in zip(self._push, values, strict=True):
                array[ended] = value
        if not numba:
            truncated = self._end_step(reward, terminated, index)
        return obs, reward, terminated, truncated, info

    def _draw_normals(self, out: np.ndarray, columns: np.ndarray, where: np.ndarray | None = None) -> None:
        """Standard normal draws from the batch's generator into ``out`` (N, C): env by env (only the envs
        ``where`` is True), the given ``columns`` of each; the rest keeps its values."""
        if self.backend == "numba":
            _kernels().standard_normals(self.np_random, out, columns, where)
            return
        rows = np.arange(len(out)) if where is None else np.flatnonzero(where)
        out[np.ix_(rows, columns)] = self.np_random.standard_normal((len(rows), len(columns)))

    def _segway(self) -> tuple[physics.Model, np.ndarray | float]:
        """(physics.Model, max_torque) of every env for the numpy backend: arrays with machine randomisation."""
        if not self.task.machine.enabled:
            return self._nominal_machine
        params = ParamsTuple(*self._machine_table)
        return physics.model(params), params.max_torque

    def _physics_arguments(self, a: np.ndarray, advance: bool) -> tuple:
        """The physics arguments of :func:`segway_gym.envs.planar.kernels.step` (``advance`` False: no physics):
        None for each model that is off, so that numba compiles it out; a reset passes what a step passes."""
        task = self.task
        actuator, pushes = task.actuator, task.pushes.enabled
        return (self._state, a, *self._nominal_machine, advance, task.dt, task.substeps,
                self._torque if self._torque_in_kernel else None,
                self._machine_table if task.machine.enabled else None,
                self._history if task.history_length > 1 or task.observe_actions else None, actuator.action_delay,
                self._torque_noise[:, 0] if actuator.torque_noise > 0 else None, actuator.torque_noise,
                self._push if pushes else None, self._steps, self._force if pushes else None,
                actuator.motor_time_constant if actuator.motor_time_constant > 0 else None)

    def _advance(self, a: np.ndarray) -> None:
        """The numpy backend's step of every env in place: the step sequence's actuator, push and physics
        (:func:`segway_gym.envs.planar.step.actuate`). (The numba backend does this inside its step kernel:
        :meth:`_observe` with ``advance``.)"""
        task = self.task
        actuator = task.actuator
        push_start, push_end, push_force = self._push
        history = self._history
        history[1:] = history[:-1]
        history[0] = a
        segway, max_torque = self._segway()
        force = 0.0
        if task.pushes.enabled:
            force = self._force
            force[:] = disturbances.push_at(self._steps, push_start, push_end, push_force)
        moved = actuate(tuple(self._state), self._torque, history[actuator.action_delay], max_torque,
                        self._torque_noise[:, 0], actuator.torque_noise, force, actuator.motor_time_constant, task.dt,
                        task.substeps, segway, self._move, np.sin, np.cos, np.minimum, np.maximum)
        for row in range(4):
            self._state[row] = moved[row]
        self._torque[:] = moved[4]

    def _observe(self, a: np.ndarray, only: np.ndarray | None = None, new_episodes: np.ndarray | None = None,
                 advance: bool = False, restart: tuple[np.ndarray, np.ndarray] | None = None,
                 truncated: np.ndarray | None = None):
        """(obs, reward, terminated, info) of the current states under the clipped actions ``a``.

        With ``only`` (a partial reset), only those envs draw new sensor noise: the others keep their last
        draws, so their observation is the one they last returned. ``new_episodes`` (a reset's mask) puts
        those envs' machines into info. With ``advance`` (numba backend), one compiled call first advances
        every env and then puts the ``restart`` ones (index, starts) at their new starts; it also counts the
        steps and fills ``truncated`` and ``_prev_done`` (:func:`segway_gym.envs.planar.kernels.step`).
        """
        task, n = self.task, self.num_envs
        sensor = task.sensor
        if sensor.noisy:
            self._draw_normals(self._obs_noise, self._noisy_components, only)
        obs = np.empty((n, 4 + task.command_columns + task.observe_actions), dtype=np.float32)
        # (x_ref, v_ref) of the cost: this step's command where it applies; None (the origin) for the kernel.
        position_reference, velocity_reference = (
            r if isinstance(r, np.ndarray) else None
            for r in commands.cost_references(task.commands.kind, self._scored_reference))
        if self.backend == "numba":
            terms = np.empty((COST + 1, n))  # the terms and their sum; fresh each step: info holds views
            energy, reward, terminated = np.empty(n), np.empty(n), np.empty(n, dtype=bool)
            with self._threads.timed():  # this step's thread count, and its time for the choice
                diverged = _kernels().step(
                    *self._physics_arguments(a, advance), *(restart or _NO_RESTART), self._weights_tuple,
                    task.tilt_limit, task.track_limit, obs, terms, energy, reward, terminated,
                    self._tilt_bias if sensor.tilt_bias > 0 else None, self._obs_noise if sensor.noisy else None,
                    sensor.obs_noise, sensor.position_resolution, position_reference, velocity_reference,
                    self._reference if task.commands.enabled else None,
                    None if self._torque_in_kernel else self._torque, self.max_episode_steps,
                    np.empty(n, dtype=bool) if truncated is None else truncated, self._prev_done)
            cost = terms[COST]
        else:
            state = tuple(self._state)
            *terms, cost, reward, energy = outcome(
                state, a, task.weights, 0.0 if position_reference is None else position_reference,
                0.0 if velocity_reference is None else velocity_reference, self._segway()[0], np.cos, np.fmin)
            terminated = is_terminal(state[0], state[1], task.tilt_limit, task.track_limit)
            reading = state
            if sensor.enabled:
                reading = disturbances.sense(state, self._tilt_bias, tuple(self._obs_noise.T), sensor.obs_noise,
                                             sensor.position_resolution, np.floor)
            reading = np.stack(reading, axis=1)
            if terminated.any():  # the few envs that ended: their reading clipped into the space, NaN read as 0
                reading[terminated] = [[in_bounds(v, OBSERVATION_BOUND) for v in row]
                                       for row in reading[terminated].tolist()]
            obs[:, :4] = reading
            if task.commands.enabled:
                obs[:, 4] = self._reference
            obs[:, 4 + task.command_columns:] = self._history[:task.observe_actions].T
            diverged = not np.isfinite(energy.sum())  # finite exactly when the states are (or it overflows)
        if diverged:
            self._warn_diverged_once()
        info = step_info(terms, cost, self._torque.copy(), energy)
        if task.pushes.enabled:
            info["push_force"] = self._force.copy()
        if task.commands.enabled:
            info["command"] = self._scored_reference.copy()
        if task.machine.enabled and new_episodes is not None:
            # A reset's info (an autoreset's new machines are in ``machines``, not copied into each step's info).
            info[PARAMS_INFO] = self.machines
            info[f"_{PARAMS_INFO}"] = new_episodes.copy()
        return obs, reward, terminated, info

    def _new_renderer(self, alone: bool):
        from segway_gym.envs.planar.rendering import SegwayRenderer

        return SegwayRenderer(self.task.params, self.task.track_limit, self.metadata["render_fps"],
                              *((600, 400) if alone else (300, 200)))

    def _draw_env(self, renderer, i: int) -> None:
        renderer.draw(self._state[:, i], self._torque[i], self._steps[i] * self.task.dt, push_force=self._force[i],
                      command=self._reference[i] if self.task.commands.enabled else None,
                      command_kind=self.task.commands.kind)
