"""The two-wheeled batch's compiled passes: the motors and mechanics, and the path search, by numba.

As :mod:`segway_gym.envs.kernels` does for the planar envs, nothing here
restates a formula or a step: :func:`mechanics` calls the very functions of
:mod:`segway_gym.envs.two_wheel_step` and :mod:`segway_gym.sim.two_wheel` (and,
through them, the planar :mod:`segway_gym.sim.physics` and the motor of
:mod:`segway_gym.sim.disturbances`), and :func:`follow` the single env's
:func:`segway_gym.envs.paths.follow_into`, compiled as they are, with the
branch-free sine and cosine of :mod:`segway_gym.sim.trig`, env by env, in
parallel over the cores. They replace the two parts of
:class:`~segway_gym.envs.TwoWheelVectorEnv`'s step that are arithmetic on every
env: the motors with the four RK4 stages (half a nominal step's time on
numpy), and the nearest-point search with the path's errors (a third of a
path step's). The draws of new episodes (their paths), the reward and the
observation stay the numpy backend's.

Needs ``pip install "segway-gym[fast]"``. Compiling a variant (with or without
pushes) takes 15-30 s on first use, then it loads from numba's on-disk cache;
the kernels close over a digest of the modules they compile in, so that
editing them recompiles them (see :mod:`segway_gym.envs.kernels`).
"""

from __future__ import annotations

import hashlib
import inspect
import types

import numba
from numba.extending import register_jitable

from segway_gym.envs import kernels, paths, two_wheel_step
from segway_gym.sim import disturbances, physics, trig, two_wheel

for _function in (two_wheel.planar_fields, two_wheel.model):
    register_jitable(_function)


def _module(module, functions: dict) -> types.ModuleType:
    """A stand-in for ``module`` whose functions are the compiled ``functions``: the two-wheeled code calls the
    planar physics as ``physics.name``, and numba resolves such an attribute on whatever module the global is."""
    stand_in = types.ModuleType(module.__name__)
    vars(stand_in).update(functions)
    return stand_in


_two_wheel = kernels.inlined(two_wheel, ("equations_of_motion", "accelerations", "state_derivative", "rk4_stages",
                                         "rk4_step", "integrate", "integrate_lagged"),
                             {"physics": _module(physics, kernels.compiled_physics)})
_step = kernels.inlined(two_wheel_step, ("actuate",),
                        {"two_wheel": _module(two_wheel, _two_wheel),
                         "motor_command": kernels.compiled_disturbances["motor_command"]})
actuate = _step["actuate"]
follow_into = kernels.inlined(paths, ("wrap_angle", "in_frame", "follow_into"))["follow_into"]
sin, cos = kernels.sin, kernels.cos

SOURCES_DIGEST = hashlib.sha256(b"".join(
    inspect.getsource(module).encode() for module in (physics, disturbances, trig, two_wheel, two_wheel_step, paths))
).hexdigest()
"""A digest of the modules the kernel compiles in; part of its cache key (:mod:`segway_gym.envs.kernels`)."""


assert len(two_wheel.TWO_WHEEL_FIELDS) == 13, "machine_at reads the machine's fields one by one"


@register_jitable
def machine_at(machines, i):
    """Env i's ``two_wheel.TwoWheelModel`` and motor limit (N·m) from the (13, N) machines (rows in
    TwoWheelParams' field order)."""
    params = two_wheel.TwoWheelParamsTuple(machines[0, i], machines[1, i], machines[2, i], machines[3, i],
                                           machines[4, i], machines[5, i], machines[6, i], machines[7, i],
                                           machines[8, i], machines[9, i], machines[10, i], machines[11, i],
                                           machines[12, i])
    return two_wheel.model(params), params.max_torque


def _kernel(digest: str):
    """The compiled kernels, closed over ``digest`` (:data:`SOURCES_DIGEST`)."""

    @numba.njit(cache=True, parallel={"fusion": False}, fastmath={"contract"})
    def mechanics(state, torques, commanded, machines, noise, torque_noise, force, time_constant, dt, substeps):
        """Every env's :func:`~segway_gym.envs.two_wheel_step.actuate`, in place: ``state`` (7, N) moves over
        ``dt``, ``torques`` (2, N) receives each wheel's applied torque (N·m; the lagging motors' state).

        ``commanded`` (2, N): the actions the motors obey (``action_delay`` steps old). ``machines`` (13, N)
        gives each env its machine, or (13, 1) one for all (the machine's coefficients are computed in the
        loop: a nested named tuple cannot be handed to a parallel loop). ``noise`` (N, 2): standard normal
        draws, times ``torque_noise`` (N·m) on each wheel's command. ``force`` (2, N): each env's push (N,
        floor axes), or None. ``time_constant`` (s): the motors' lag, 0 for none.
        """
        digest  # noqa: B018  (a closure cell: part of the cache key)
        count = machines.shape[1]
        for i in numba.prange(state.shape[1]):
            machine, max_torque = machine_at(machines, i % count)  # column 0 when shared
            if force is not None:
                push_x, push_y = force[0, i], force[1, i]
            else:
                push_x, push_y = 0.0, 0.0
            s = (state[0, i], state[1, i], state[2, i], state[3, i], state[4, i], state[5, i], state[6, i])
            moved, left, right = actuate(s, torques[0, i], torques[1, i], commanded[0, i], commanded[1, i],
                                         max_torque, noise[i, 0], noise[i, 1], torque_noise, push_x, push_y,
                                         time_constant, dt, substeps, machine, sin, cos, min, max)
            for k in range(7):
                state[k, i] = moved[k]
            torques[0, i] = left
            torques[1, i] = right

    @numba.njit(cache=True, parallel=True, fastmath={"contract"})
    def follow(path, index, state, low, high, lookahead_steps, path_spacing, cross_track, heading_error, progress,
               ahead):
        """Every env's :func:`~segway_gym.envs.paths.follow_into` on its path (N, points, 3), in place: ``index``
        (N,) moves to each env's nearest point, searched in ``index + low`` to ``index + high - 1`` (an index
        below 0, a new episode's, first searches the whole path, as the numpy batch does), from the (7, N)
        ``state``; ``cross_track``, ``heading_error``, ``progress`` (N,) and ``ahead`` (N, 2·lookaheads)
        receive the errors there."""
        digest  # noqa: B018
        points = path.shape[1]
        for i in numba.prange(path.shape[0]):
            x, y, heading = state[0, i], state[1, i], state[2, i]
            start = index[i]
            if start < 0:
                start = follow_into(path[i], 0, x, y, heading, 0, points, lookahead_steps, path_spacing, ahead[i],
                                    cos, sin)[0]
            index[i], cross_track[i], heading_error[i], progress[i] = follow_into(
                path[i], start, x, y, heading, low, high, lookahead_steps, path_spacing, ahead[i], cos, sin)

    return mechanics, follow


mechanics, follow = _kernel(SOURCES_DIGEST)
