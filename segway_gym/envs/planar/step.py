"""The one step sequence of every Segway env, as pure functions of one env's values (or of arrays of them).

A step of :class:`~segway_gym.envs.SegwayEnv`, of the numpy batch and of the
numba kernel (:mod:`segway_gym.envs.planar.kernels`) is the same sequence:

1. the action joins the history of the last actions; the motor is commanded
   the one of ``action_delay`` steps ago (the env's container does this);
2. :func:`actuate`: the command, with torque noise, saturated at the motor's
   limit, then the mechanics over ``dt`` with the push of this step, the motor
   applying its torque at once (:func:`held`) or through its lag (:func:`lagged`);
3. :func:`outcome`: the cost terms, the cost, the reward and the energy, and
   :func:`~segway_gym.envs.planar.task.is_terminal`, on the true state after the step;
4. :func:`~segway_gym.sim.disturbances.sense`: what the sensors read of that
   state (and, where the episode ended, the reading clipped into the
   observation space by :func:`in_bounds`);
5. :func:`step_info`: the info dict, with the same keys from every env.

Like :mod:`segway_gym.sim.physics`, each function is plain arithmetic on what
it is handed, with the math functions passed in (``sin``, ``cos``, ``minimum``,
``maximum``, ``floor``): Python floats for the single env, numpy arrays for the
batch, and numba compiles the very same functions into its kernel (where they
return flat tuples: numba's array analysis trips on tuples of tuples from
inlined code). What the envs hold around them (the history, the schedules of
pushes and commands, the random draws) is the envs' own; the draws come in one
order that :class:`~segway_gym.envs.planar.task.SegwayTask` defines.

>>> import math
>>> from segway_gym import SegwayParams
>>> from segway_gym.sim import physics
>>> segway = physics.model(SegwayParams())
>>> x, phi, x_dot, phi_dot, torque = actuate((0.0, 0.05, 0.0, 0.0), 0.0, 0.5, 200.0, 0.0, 0.0, 0.0, 0.0, 0.01, 1,
...                                          segway, held, math.sin, math.cos, min, max)
>>> torque                                 # half the motor's limit, applied at once
100.0
"""

from __future__ import annotations

from segway_gym.envs.core.reward import reward_from_cost
from segway_gym.envs.planar.reward import COST_TERMS, cost_terms, total_cost
from segway_gym.sim.disturbances import motor_command
from segway_gym.sim.physics import integrate, integrate_lagged, mechanical_energy

COST, REWARD, ENERGY = len(COST_TERMS), len(COST_TERMS) + 1, len(COST_TERMS) + 2
"""Where :func:`outcome`'s cost, reward and energy stand in the flat tuple it returns, after the terms in the
order of ``COST_TERMS``: flat for numba, and read by these names outside the compiled loops."""

_TILT, _TILT_RATE, _POSITION, _VELOCITY, _TORQUE = COST_TERMS


def held(state, torque, command, time_constant, dt, substeps, segway, sin, cos, force):
    """The mechanics over ``dt`` with the motor applying ``command`` (N·m) at once: ``(x, phi, x_dot, phi_dot,
    torque)``; ``torque`` and ``time_constant`` are not used (the signature is :func:`lagged`'s)."""
    x, phi, x_dot, phi_dot = integrate(state, command, dt, substeps, segway, sin, cos, force)
    return x, phi, x_dot, phi_dot, command


def lagged(state, torque, command, time_constant, dt, substeps, segway, sin, cos, force):
    """The mechanics over ``dt`` with a motor whose torque (N·m, from ``torque``) follows ``command`` as a
    first-order lag of ``time_constant`` (s): ``(x, phi, x_dot, phi_dot, torque at the end)``."""
    return integrate_lagged(state, torque, command, time_constant, dt, substeps, segway, sin, cos, force)


def actuate(state, torque, commanded, max_torque, noise, torque_noise, force, time_constant, dt, substeps, segway,
            move, sin, cos, minimum, maximum):
    """One step of the machine: ``(x, phi, x_dot, phi_dot, torque)`` after ``dt``.

    The motor is commanded ``commanded`` × ``max_torque`` plus ``torque_noise`` × the standard normal
    ``noise``, saturated at ±max_torque (:func:`~segway_gym.sim.disturbances.motor_command`); ``move``
    (:func:`held` or :func:`lagged`) applies it with the push ``force`` (N) held over the step. ``torque``
    is the applied torque before the step (the lag's state).
    """
    command = motor_command(commanded, max_torque, noise, torque_noise, minimum, maximum)
    return move(state, torque, command, time_constant, dt, substeps, segway, sin, cos, force)


def outcome(state, action, weights, position_reference, velocity_reference, segway, cos, minimum):
    """What a step earns on the true ``state`` after it and the clipped ``action``: the five cost terms of
    :data:`~segway_gym.envs.planar.reward.COST_TERMS`, their sum (the cost), the reward and the mechanical energy (J),
    as one flat tuple of eight. (The termination is :func:`~segway_gym.envs.planar.task.is_terminal`.)

    ``minimum`` is ``min`` for floats and ``numpy.fmin`` for arrays (a NaN cost counts as the cap).
    """
    tilt, tilt_rate, position, velocity, torque = cost_terms(state, action, weights, position_reference,
                                                             velocity_reference)
    cost = total_cost((tilt, tilt_rate, position, velocity, torque))
    return (tilt, tilt_rate, position, velocity, torque, cost, reward_from_cost(cost, weights, minimum),
            mechanical_energy(state, segway, cos))


def step_info(terms, cost, torque, energy):
    """The info of a step (or a reset) in every env: the five cost terms by name (the first five items of
    ``terms``), their sum ``cost``, the applied ``torque`` (N·m) and the mechanical ``energy`` (J); floats for one
    env, arrays for a batch."""
    return {_TILT: terms[0], _TILT_RATE: terms[1], _POSITION: terms[2], _VELOCITY: terms[3], _TORQUE: terms[4],
            "cost": cost, "torque": torque, "energy": energy}
