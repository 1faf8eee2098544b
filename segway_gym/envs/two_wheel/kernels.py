"""The two-wheeled batch's compiled passes, by numba: the motors and the mechanics, then the rest of the step.

As :mod:`segway_gym.envs.planar.kernels` does for the planar envs, nothing here
restates a formula or a step: the kernels call the very functions of
:mod:`segway_gym.envs.two_wheel.step`, :mod:`segway_gym.sim.two_wheel`,
:mod:`segway_gym.envs.two_wheel.paths` and :mod:`segway_gym.envs.two_wheel.task` (and,
through them, the planar :mod:`segway_gym.sim.physics`, the motor of
:mod:`segway_gym.sim.disturbances` and the reward of
:mod:`segway_gym.envs.planar.reward`), compiled as they are, with the branch-free sine
and cosine of :mod:`segway_gym.sim.trig`, env by env, in parallel over the
cores. A step of :class:`~segway_gym.envs.TwoWheelVectorEnv` is two calls, with
the draws of new episodes between them (numpy's generator, as the numpy
backend draws them):

* :func:`mechanics`: each env's motors and RK4 step
  (:func:`~segway_gym.envs.two_wheel.step.actuate`). With the models that are
  off passed as None, the nominal loop reads the state and the commands and
  writes only the state, a loop LLVM vectorises; so the shared machine comes as
  a flat tuple of numbers (an array's entries might alias the state, and their
  loads would stay in the loop), and each component is stored by name;
* :func:`observe`: the new episodes' paths (:func:`~segway_gym.envs.two_wheel.paths.curve_into`),
  then each env's task errors (the path search, :func:`~segway_gym.envs.two_wheel.paths.follow_into`,
  or the commands'), what the step earns (:func:`~segway_gym.envs.two_wheel.step.outcome`),
  the termination, the applied torques, the sensors' reading
  (:func:`~segway_gym.envs.two_wheel.step.sense`) and the observation row.

The single env's ``backend="numba"`` has a kernel of its own, :func:`step_one`:
one env's action history, :func:`~segway_gym.envs.two_wheel.step.actuate`,
task errors, :func:`~segway_gym.envs.two_wheel.step.outcome`, termination and
observation (:func:`write_observation`, the batch's row writer) in one call,
with libm's sine and cosine (``math``'s, which the Python step calls) and no
parallel loop; the env keeps the draws, the pushes and the info in Python, and
a new episode's path comes from :func:`build_path` and :func:`search_path`. Its
arguments are plain tuples and arrays, the task's numbers two arrays
(:func:`single_step_constants`): numba unboxes a named tuple ten times slower,
and an array faster than a dozen numbers, which the step would pay every call.

Needs ``pip install "segway-gym[fast]"``. Compiling a variant (by the task and
the models that are on) takes 30-90 s on first use, then it loads from numba's
on-disk cache; the kernels close over a digest of the modules they compile in,
so that editing them recompiles them (see :mod:`segway_gym.envs.planar.kernels`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.extending import register_jitable

from segway_gym.envs.core import compiling
from segway_gym.envs.core.compiling import inlined, stand_in
from segway_gym.envs.core.contract import OBSERVATION_BOUND
from segway_gym.envs.two_wheel import paths
from segway_gym.envs.two_wheel import step as two_wheel_step
from segway_gym.envs.two_wheel import task as two_wheel_task
from segway_gym.envs.two_wheel.step import ENERGY, REWARD
from segway_gym.sim import physics, two_wheel

for _function in (two_wheel.planar_fields, two_wheel.model):
    register_jitable(_function)


_two_wheel = inlined(two_wheel, ("equations_of_motion", "accelerations", "state_derivative", "rk4_stages",
                                         "rk4_step", "integrate", "integrate_lagged", "kinetic_energy",
                                         "potential_energy", "mechanical_energy"),
                             {"physics": stand_in(physics, compiling.physics)})
_task = inlined(two_wheel_task, ("cost_terms", "is_terminal"))
_calls = {"two_wheel": stand_in(two_wheel, _two_wheel), "motor_command": compiling.motor_command,
          "cost_terms": _task["cost_terms"], "reward_from_cost": compiling.reward_from_cost}
_step = inlined(two_wheel_step, ("actuate", "sense", "outcome"), _calls)
actuate, sense, outcome = _step["actuate"], _step["sense"], _step["outcome"]
is_terminal = _task["is_terminal"]
motor_command = compiling.motor_command
in_bounds = compiling.in_bounds


@numba.njit(inline="always")
def _running_sums(values, out):
    """:func:`segway_gym.envs.two_wheel.paths.running_sums` in loops (numba's ``cumsum`` has no ``axis``): the same
    additions in the same order."""
    for i in range(values.shape[0]):
        total = 0.0
        for j in range(values.shape[1]):
            total += values[i, j]
            out[i, j] = total


follow_into = inlined(paths, ("wrap_angle", "in_frame", "follow_into"))["follow_into"]
curve_into = inlined(paths, ("curve_into",), {"running_sums": _running_sums})["curve_into"]
sin, cos = compiling.sin, compiling.cos


@numba.njit(inline="always")
def _elementwise(function, x):
    """``function`` of each element of the array ``x``: trig's sine and cosine as the array functions that
    :func:`~segway_gym.envs.two_wheel.paths.curve_into` takes (a loop LLVM vectorises)."""
    out = np.empty(x.shape)
    flat, values = out.reshape(-1), np.ascontiguousarray(x).reshape(-1)
    for k in range(flat.shape[0]):
        flat[k] = function(values[k])
    return out


@numba.njit(inline="always")
def _sines(x):
    return _elementwise(sin, x)


@numba.njit(inline="always")
def _cosines(x):
    return _elementwise(cos, x)


@numba.njit(inline="always")
def write_observation(row, reading, references, path, cross_track, heading_error, ahead, history, observe_actions, i,
                      done):
    """Env ``i``'s observation into its float32 ``row``, in the layout of ``TwoWheelTask.observation_space``: the
    sensors' ``reading``, then the commands ``references`` (2, N; None on a path) or, given a ``path``, its errors and
    the lookahead points ``ahead`` (N, 2·lookaheads), then the last ``observe_actions`` actions of ``history``
    (L, 2, N); clipped into the space, NaN read as 0, from the float64 values where the episode is ``done`` (as
    the numpy backend and the Python step clip them)."""
    first_action = 6 if path is None else 6 + ahead.shape[1]
    row[0], row[1], row[2], row[3] = reading[0], reading[1], reading[2], reading[3]
    # Each optional argument is tested for None itself, which numba decides as it compiles.
    if references is not None:
        row[4], row[5] = references[0, i], references[1, i]
    if path is not None:
        row[4], row[5] = cross_track, heading_error
        for k in range(ahead.shape[1]):
            row[6 + k] = ahead[i, k]
    for j in range(observe_actions):
        row[first_action + 2 * j] = history[j, 0, i]
        row[first_action + 2 * j + 1] = history[j, 1, i]
    if done:
        for k in range(4):
            row[k] = in_bounds(reading[k], OBSERVATION_BOUND)
        if references is not None:
            row[4] = in_bounds(references[0, i], OBSERVATION_BOUND)
            row[5] = in_bounds(references[1, i], OBSERVATION_BOUND)
        if path is not None:
            row[4] = in_bounds(cross_track, OBSERVATION_BOUND)
            row[5] = in_bounds(in_bounds(heading_error, OBSERVATION_BOUND), math.pi)
            for k in range(ahead.shape[1]):
                row[6 + k] = in_bounds(ahead[i, k], OBSERVATION_BOUND)
        for j in range(observe_actions):
            row[first_action + 2 * j] = in_bounds(history[j, 0, i], OBSERVATION_BOUND)
            row[first_action + 2 * j + 1] = in_bounds(history[j, 1, i], OBSERVATION_BOUND)


SOURCES_DIGEST = compiling.sources_digest(two_wheel, two_wheel_step, two_wheel_task, paths)
"""A digest of the modules the kernel compiles in; part of its cache key
(:func:`~segway_gym.envs.core.compiling.sources_digest`)."""


MODEL_ROWS = len(physics.Model._fields) + len(two_wheel.TwoWheelModel._fields) - 1 + 1
"""Rows of the kernels' machines array: the sagittal model's coefficients, the rest of the TwoWheelModel's,
then the motor limit."""
assert MODEL_ROWS == 16, "model_at reads the model's coefficients one by one"


def model_columns(machines):
    """The (:data:`MODEL_ROWS`, count) array the kernels read each env's machine from (:func:`model_at`), for
    the (len(TWO_WHEEL_FIELDS), count) ``machines``: :func:`~segway_gym.sim.two_wheel.model`'s coefficients,
    computed once per episode rather than in every pass."""
    params = two_wheel.TwoWheelParamsTuple(*machines)
    return model_column(two_wheel.model(params), params.max_torque)


def model_column(machine, max_torque):
    """The :func:`model_columns` rows of a ``two_wheel.TwoWheelModel`` and its motor limit: (:data:`MODEL_ROWS`,)
    for a model of floats (the single env's), (:data:`MODEL_ROWS`, count) for one of arrays."""
    return np.array([*machine.sagittal, *machine[1:], max_torque])


@register_jitable
def model_at(models, i):
    """Env i's ``two_wheel.TwoWheelModel`` and motor limit (N·m) from the :func:`model_columns` array."""
    sagittal = physics.Model(models[0, i], models[1, i], models[2, i], models[3, i], models[4, i], models[5, i])
    return two_wheel.TwoWheelModel(sagittal, models[6, i], models[7, i], models[8, i], models[9, i], models[10, i],
                                   models[11, i], models[12, i], models[13, i], models[14, i]), models[15, i]


def _path_kernel(digest: str):
    """The compiled path builder, closed over ``digest`` (:data:`SOURCES_DIGEST`). Its own factory: a kernel
    that held it in a closure cell would change its cache key in every process (numba keys on the cells)."""

    @numba.njit(cache=True, fastmath={"contract"})
    def build_path(path, uniforms, max_curvature, wavelength_low, wavelength_high, spacing):
        """One env's path, ``path`` (1, points, 3), from its (1, draws) ``uniforms``
        (:func:`~segway_gym.envs.two_wheel.paths.curve_into`). Compiled on its own, not inlined: the batch calls it in a
        parallel loop over the new episodes, and numba's parallel array analysis does not follow the
        broadcasting of its array code."""
        digest  # noqa: B018
        path[0, 0, 0] = 0.0
        path[0, 0, 1] = 0.0
        curve_into(path, uniforms, max_curvature, wavelength_low, wavelength_high, spacing, _sines, _cosines)

    return build_path


build_path = _path_kernel(SOURCES_DIGEST)


def _kernel(digest: str):
    """The compiled kernels, closed over ``digest`` (:data:`SOURCES_DIGEST`)."""

    @numba.njit(cache=True, parallel={"fusion": False}, fastmath={"contract"})
    def mechanics(state, torques, commanded, machines, nominal, noise, torque_noise, force, time_constant, dt,
                  substeps):
        """Every env's :func:`~segway_gym.envs.two_wheel.step.actuate`, in place: ``state`` (7, N) moves over
        ``dt``.

        ``commanded`` (2, N): the actions the motors obey (``action_delay`` steps old). ``machines``
        (:data:`MODEL_ROWS`, N, :func:`model_columns`) gives each env its machine, or None: ``nominal``, a
        ``TwoWheelParamsTuple`` of numbers, is every env's. ``noise`` (2, N): standard normal draws, times
        ``torque_noise`` (N·m) on each wheel's command, or None. ``force`` (2, N): each env's push (N, floor
        axes), or None. ``time_constant`` (s): the motors' lag, or None for none; with it, ``torques`` (2, N)
        holds the applied torques (N·m) and receives the new ones (without it, :func:`observe` writes them).
        """
        digest  # noqa: B018  (a closure cell: part of the cache key)
        for i in numba.prange(state.shape[1]):
            if machines is not None:
                machine, max_torque = model_at(machines, i)
            else:
                machine, max_torque = two_wheel.model(nominal), nominal.max_torque
            if noise is not None:
                left_noise, right_noise = noise[0, i], noise[1, i]
            else:
                left_noise, right_noise = 0.0, 0.0
            if force is not None:
                push_x, push_y = force[0, i], force[1, i]
            else:
                push_x, push_y = 0.0, 0.0
            # One call of actuate for both cases: two inlined copies trip numba's array analysis.
            if time_constant is not None:
                lag, left, right = time_constant, torques[0, i], torques[1, i]
            else:
                lag, left, right = 0.0, 0.0, 0.0
            s = (state[0, i], state[1, i], state[2, i], state[3, i], state[4, i], state[5, i], state[6, i])
            moved, left, right = actuate(s, left, right, commanded[0, i], commanded[1, i], max_torque, left_noise,
                                         right_noise, torque_noise, push_x, push_y, lag, dt, substeps, machine, sin,
                                         cos, min, max)
            if time_constant is not None:
                torques[0, i] = left
                torques[1, i] = right
            # Stored by name: a loop over the components indexes the tuple at run time, and the loop stays scalar.
            state[0, i] = moved[0]
            state[1, i] = moved[1]
            state[2, i] = moved[2]
            state[3, i] = moved[3]
            state[4, i] = moved[4]
            state[5, i] = moved[5]
            state[6, i] = moved[6]

    @numba.njit(cache=True, parallel={"fusion": False}, fastmath={"contract"})
    def observe(state, actions, machines, nominal, weights, tilt_limit, path_limit, scored, references, path,
                index, restart, path_uniforms, curve, window, lookahead_steps, path_spacing, path_speed, ahead,
                commanded, write_torques, noise, torque_noise, torques, tilt_bias, sensor_noise, obs_noise, history,
                observe_actions, obs, terms, reward, energy, terminated, progress):
        """Every env's errors, earnings, termination and observation from its (7, N) ``state`` after the step,
        in place.

        * ``actions`` (2, N): the clipped actions; ``machines``/``nominal`` as :func:`mechanics`;
          ``weights``: a ``TwoWheelWeightsTuple``.
        * Riding (``path`` None): each step is scored against the commands ``scored`` (2, N) and the
          observation shows ``references`` (2, N), the next step's.
        * ``restart``: the envs that began an episode in this step (an index array, empty for none).
        * The path: ``path`` (N, points, 3); the first ``len(path_uniforms)`` envs of ``restart`` first get the
          paths of their rows of ``path_uniforms`` (no rows: no new paths), with ``curve`` = (max_curvature,
          wavelength_low, wavelength_high) and ``path_spacing``. ``index`` (N,) moves to each env's nearest point,
          searched in ``window`` about the last (an index below 0, a new episode's, first searches the whole path);
          ``ahead`` (N, 2·lookaheads) receives the lookahead points, ``progress`` (N,) the arc length reached.
        * ``commanded`` (2, N), where ``write_torques`` (not where the motors lag, nor on a reset): ``torques``
          (2, N) receives each
          wheel's motor command (:func:`~segway_gym.sim.disturbances.motor_command`, with ``noise`` (2, N) or
          None, times ``torque_noise``), the torque that acted over the step; 0 for the envs of ``restart``.
        * The sensors: ``tilt_bias`` (N,) or None, ``sensor_noise`` (4, N) standard normals or None, times the
          four standard deviations ``obs_noise``; then the last ``observe_actions`` actions of ``history``
          (L, 2, N).
        * Out: ``obs`` (N, width) float32, clipped into the space where an episode ended; ``terms`` (8, N):
          the seven cost terms and the cost; ``reward``, ``energy``, ``terminated`` (N,).
        """
        digest  # noqa: B018
        # The optional arrays that a reset and a step of one task pass differently are always arrays (empty, or
        # beside a flag), so that both run one compiled variant: each variant costs 15-40 s to compile.
        if path is not None:  # the new episodes' paths, a few microseconds each: in parallel too
            for j in numba.prange(path_uniforms.shape[0]):
                i = restart[j]
                build_path(path[i:i + 1], path_uniforms[j:j + 1], curve[0], curve[1], curve[2], path_spacing)
        for i in numba.prange(state.shape[1]):
            s = (state[0, i], state[1, i], state[2, i], state[3, i], state[4, i], state[5, i], state[6, i])
            if machines is not None:
                machine, max_torque = model_at(machines, i)
            else:
                machine, max_torque = two_wheel.model(nominal), nominal.max_torque
            # Each optional array is used under a test of its own None-ness, which numba decides as it compiles.
            speed_error, yaw_rate_error, cross_track, heading_error = 0.0, 0.0, 0.0, 0.0
            if scored is not None:
                speed_error, yaw_rate_error = s[4] - scored[0, i], s[5] - scored[1, i]
            if path is not None:
                points = path.shape[1]
                start = index[i]
                if start < 0:
                    start = follow_into(path[i], 0, s[0], s[1], s[2], 0, points, lookahead_steps, path_spacing,
                                        ahead[i], cos, sin)[0]
                index[i], cross_track, heading_error, progress[i] = follow_into(
                    path[i], start, s[0], s[1], s[2], window[0], window[1], lookahead_steps, path_spacing, ahead[i],
                    cos, sin)
                speed_error, yaw_rate_error = s[4] - path_speed, 0.0
            earned = outcome(s, speed_error, yaw_rate_error, cross_track, heading_error, actions[0, i],
                             actions[1, i], weights, machine, cos, min)
            for k in range(REWARD):  # the terms and the cost
                terms[k, i] = earned[k]
            reward[i] = earned[REWARD]
            energy[i] = earned[ENERGY]
            done = is_terminal(s[3], cross_track, tilt_limit, path_limit)
            terminated[i] = done
            if write_torques:
                if noise is not None:
                    left_noise, right_noise = noise[0, i], noise[1, i]
                else:
                    left_noise, right_noise = 0.0, 0.0
                torques[0, i] = motor_command(commanded[0, i], max_torque, left_noise, torque_noise, min, max)
                torques[1, i] = motor_command(commanded[1, i], max_torque, right_noise, torque_noise, min, max)
            draws = (0.0, 0.0, 0.0, 0.0)
            if sensor_noise is not None:
                draws = (sensor_noise[0, i], sensor_noise[1, i], sensor_noise[2, i], sensor_noise[3, i])
            bias = tilt_bias[i] if tilt_bias is not None else 0.0
            write_observation(obs[i], sense(s, bias, draws, obs_noise), references, path, cross_track, heading_error,
                              ahead, history, observe_actions, i, done)
        if write_torques:
            for j in range(restart.shape[0]):  # a new episode starts with its motors at rest
                torques[0, restart[j]] = 0.0
                torques[1, restart[j]] = 0.0

    return mechanics, observe


mechanics, observe = _kernel(SOURCES_DIGEST)


@numba.njit(inline="always")
def _libm_sin(x):
    return math.sin(x)


@numba.njit(inline="always")
def _libm_cos(x):
    return math.cos(x)


@numba.njit(inline="always")
def _weights(values):
    """The ``TwoWheelWeightsTuple`` of the nine numbers ``values`` (numba unboxes a named tuple argument about
    ten times slower than an array)."""
    return two_wheel_task.TwoWheelWeightsTuple(values[0], values[1], values[2], values[3], values[4], values[5],
                                               values[6], values[7], values[8])


assert len(two_wheel_task.TWO_WHEEL_WEIGHT_FIELDS) == 9, "_weights reads the weights one by one"


def single_step_constants(task) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`step_one` reads of ``task`` (a ``TwoWheelTask``) every step: ``(values, counts,
    lookahead_steps, ahead)``, the numbers in the order it unpacks them (the torque noise, the motors' time
    constant, dt, the path's spacing and speed, the two limits, the sensors' four standard deviations, the nine
    weights; then substeps, the search window, the delay and the actions observed), and the lookahead points'
    buffer."""
    values = np.array([task.torque_noise, task.motor_time_constant, task.dt, task.path.path_spacing,
                       task.path.path_speed, task.tilt_limit, task.path_limit, *task.obs_noise,
                       *task.weights.as_tuple()])
    counts = np.array([task.substeps, *task.path.window(task.dt), task.action_delay, task.observe_actions],
                      dtype=np.int64)
    return values, counts, task.path.lookahead_steps.astype(np.int64), np.zeros(2 * len(task.path.lookahead))


def _single_kernel(digest: str):
    """The single env's compiled step, closed over ``digest`` (:data:`SOURCES_DIGEST`)."""

    @numba.njit(cache=True)
    def step_one(state, left_torque, right_torque, left_action, right_action, draws, noisy, push_x, push_y, scored,
                 shown, path, index, history, tilt_bias, machine_columns, obs, values, counts, lookahead_steps, ahead):
        """One :class:`~segway_gym.envs.TwoWheelEnv` step as the env's Python step computes it (with libm's sine
        and cosine, as ``math``'s): the clipped actions join ``history`` (L, 2, 1) and the motors obey the one of
        ``action_delay`` steps ago, then :func:`~segway_gym.envs.two_wheel.step.actuate`, the task errors,
        :func:`~segway_gym.envs.two_wheel.step.outcome`, the termination and the observation, written into the
        float32 ``obs`` (:func:`write_observation`). Returns ``(state, left torque, right torque, index,
        progress, earned, terminated)``.

        What changes every step comes first (the env passes the rest as one tuple): the state, the applied
        torques, the clipped actions, the step's standard normal ``draws`` (each wheel's torque noise first when
        ``torque_noise`` is on, then one per reading of ``noisy``, the indices of the noisy readings), the push,
        the riding commands ``scored`` (a pair, what the step is scored on) and ``shown`` (the next step's, which
        the observation shows), the path (points, 3) or None (riding), searched from ``index``
        (:func:`~segway_gym.envs.two_wheel.paths.follow_into`), the episode's ``tilt_bias`` and its machine
        (:func:`model_columns`, one column). Then the task's, from :func:`single_step_constants`: its
        numbers ``values`` and ``counts`` (two arrays: a call unboxes an array faster than a dozen numbers),
        ``lookahead_steps`` and ``ahead``, which receives the lookahead points.
        """
        digest  # noqa: B018  (a closure cell: part of the cache key)
        torque_noise, time_constant, dt, path_spacing, path_speed, tilt_limit, path_limit = (
            values[0], values[1], values[2], values[3], values[4], values[5], values[6])
        obs_noise = (values[7], values[8], values[9], values[10])
        substeps, low, high, action_delay, observe_actions = counts[0], counts[1], counts[2], counts[3], counts[4]
        machine, max_torque = model_at(machine_columns, 0)
        weights = _weights(values[11:])
        for j in range(history.shape[0] - 1, 0, -1):  # the newest action first
            history[j, 0, 0] = history[j - 1, 0, 0]
            history[j, 1, 0] = history[j - 1, 1, 0]
        history[0, 0, 0] = left_action
        history[0, 1, 0] = right_action
        drawn = 2 if torque_noise > 0 else 0
        left_noise, right_noise = (draws[0], draws[1]) if drawn else (0.0, 0.0)
        moved, left, right = actuate(state, left_torque, right_torque, history[action_delay, 0, 0],
                                     history[action_delay, 1, 0], max_torque, left_noise, right_noise, torque_noise,
                                     push_x, push_y, time_constant, dt, substeps, machine, _libm_sin, _libm_cos, min,
                                     max)
        errors = (moved[4] - scored[0], moved[5] - scored[1], 0.0, 0.0)
        progress = 0.0
        if path is not None:
            index, cross_track, heading_error, progress = follow_into(
                path, index, moved[0], moved[1], moved[2], low, high, lookahead_steps, path_spacing, ahead, _libm_cos,
                _libm_sin)
            errors = (moved[4] - path_speed, 0.0, cross_track, heading_error)
        earned = outcome(moved, errors[0], errors[1], errors[2], errors[3], left_action, right_action, weights,
                         machine, _libm_cos, min)
        done = is_terminal(moved[3], errors[2], tilt_limit, path_limit)
        noise = np.zeros(4)
        for k in range(noisy.shape[0]):
            noise[noisy[k]] = draws[drawn + k]
        reading = sense(moved, tilt_bias, (noise[0], noise[1], noise[2], noise[3]), obs_noise)
        if path is None:
            references = np.empty((2, 1))
            references[0, 0], references[1, 0] = shown[0], shown[1]
            write_observation(obs, reading, references, None, 0.0, 0.0, ahead.reshape((1, ahead.shape[0])), history,
                              observe_actions, 0, done)
        else:
            write_observation(obs, reading, None, path, errors[2], errors[3], ahead.reshape((1, ahead.shape[0])),
                              history, observe_actions, 0, done)
        return moved, left, right, index, progress, earned, done

    @numba.njit(cache=True)
    def search_path(path, index, x, y, heading, low, high, lookahead_steps, path_spacing, ahead):
        """:func:`~segway_gym.envs.two_wheel.paths.follow_into` with libm's sine and cosine: the single env's search
        of a new episode's whole path."""
        digest  # noqa: B018
        return follow_into(path, index, x, y, heading, low, high, lookahead_steps, path_spacing, ahead, _libm_cos,
                           _libm_sin)

    return step_one, search_path


step_one, search_path = _single_kernel(SOURCES_DIGEST)
