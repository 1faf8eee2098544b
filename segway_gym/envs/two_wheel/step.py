"""The step sequence of the two-wheeled envs, as pure functions of one env's values (or of arrays of them).

A step of :class:`~segway_gym.envs.TwoWheelEnv` and of its batch is the same
sequence, in the same order as the planar envs' (:mod:`segway_gym.envs.planar.step`):

1. the action joins the history of the last actions; the motors are commanded
   the one of ``action_delay`` steps ago (the env's container does this);
   :func:`actuate`: each wheel's command with its torque noise, saturated at
   its motor's limit (:func:`~segway_gym.sim.disturbances.motor_command`, the
   planar envs' own), then the mechanics of :mod:`segway_gym.sim.two_wheel` over ``dt``;
2. the task's errors on the true state after the step: the commands' (riding)
   or the path's (:func:`segway_gym.envs.two_wheel.paths.errors`);
3. :func:`outcome`: the cost terms, the cost, the reward
   (:func:`~segway_gym.envs.core.reward.reward_from_cost`, every family's)
   and the mechanical energy, and the termination (:func:`~segway_gym.envs.two_wheel.task.is_terminal`);
4. the observation: :func:`sense` (the IMU's bias and every reading's noise),
   then the commands of the next step or the path's errors, then the last
   actions, clipped into the space where the episode ended
   (:func:`~segway_gym.envs.planar.step.in_bounds`);
5. :func:`step_info`: the info dict, with the same keys from both envs.

The single env calls these with Python floats and ``math``'s functions, the
batch with numpy arrays and numpy's.

>>> import math
>>> from segway_gym.sim import two_wheel
>>> machine = two_wheel.model(two_wheel.TwoWheelParams())
>>> state, left, right = actuate((0.0,) * 7, 0.0, 0.0, 0.5, -0.5, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, 1,
...                             machine, math.sin, math.cos, min, max)
>>> left, right, state[5] < 0                   # the left wheel forwards, the right back: it turns clockwise
(50.0, -50.0, True)
"""

from __future__ import annotations

from segway_gym.envs.core.reward import reward_from_cost
from segway_gym.envs.two_wheel.task import COST_TERMS, cost_terms
from segway_gym.sim import two_wheel
from segway_gym.sim.disturbances import motor_command

COST, REWARD, ENERGY = len(COST_TERMS), len(COST_TERMS) + 1, len(COST_TERMS) + 2
"""Where :func:`outcome`'s cost, reward and energy stand in the flat tuple it returns, after the terms in the
order of ``COST_TERMS``: flat for numba, and read by these names outside the compiled loops."""


def actuate(state, left_torque, right_torque, left_command, right_command, max_torque, left_noise, right_noise,
            torque_noise, push_x, push_y, time_constant, dt, substeps, machine, sin, cos, minimum, maximum):
    """One step of the machine: ``(state after dt, left torque, right torque)`` (N·m). Each motor's command is its
    action (that of ``action_delay`` steps ago) × ``max_torque`` plus ``torque_noise`` × its standard normal draw,
    saturated at ±max_torque (the planar envs' motor). With ``time_constant`` > 0 each applied torque (from
    ``left_torque``, ``right_torque``) lags its command (:func:`~segway_gym.sim.two_wheel.integrate_lagged`); else
    the commands act at once, held over the step. The push (N, floor axes) is held."""
    left = motor_command(left_command, max_torque, left_noise, torque_noise, minimum, maximum)
    right = motor_command(right_command, max_torque, right_noise, torque_noise, minimum, maximum)
    if time_constant > 0:
        return two_wheel.integrate_lagged(state, left_torque, right_torque, left, right, time_constant, dt, substeps,
                                          machine, sin, cos, push_x, push_y)
    return two_wheel.integrate(state, left, right, dt, substeps, machine, sin, cos, push_x, push_y), left, right


def sense(state, tilt_bias, noise, obs_noise):
    """What the IMU and the wheel encoders read of ``state``: ``(pitch, pitch rate, speed, yaw rate)``, the pitch
    offset by the episode's ``tilt_bias`` (rad), each with ``obs_noise`` (its four standard deviations) × its
    standard normal draw in ``noise``."""
    return (state[3] + tilt_bias + obs_noise[0] * noise[0], state[6] + obs_noise[1] * noise[1],
            state[4] + obs_noise[2] * noise[2], state[5] + obs_noise[3] * noise[3])


def outcome(state, speed_error, yaw_rate_error, cross_track, heading_error, left_action, right_action, weights,
            machine, cos, minimum):
    """What a step earns on the true ``state`` after it, the task's errors and the clipped actions: the seven cost
    terms of :data:`~segway_gym.envs.two_wheel.task.COST_TERMS`, their sum (the cost), the reward and the
    mechanical energy (J), as one flat tuple of ten. ``minimum`` is ``min`` for floats, ``numpy.fmin`` for
    arrays (a NaN cost counts as the cap)."""
    pitch, pitch_rate = state[3], state[6]
    terms = cost_terms(pitch, pitch_rate, speed_error, yaw_rate_error, cross_track, heading_error, left_action,
                       right_action, weights)
    cost = terms[0] + terms[1] + terms[2] + terms[3] + terms[4] + terms[5] + terms[6]
    return (*terms, cost, reward_from_cost(cost, weights, minimum), two_wheel.mechanical_energy(state, machine, cos))


INFO_KEYS = (*COST_TERMS, "cost", "left_torque", "right_torque", "energy")
"""The keys of every step's info, in order (:func:`step_info`), before the pushes' and the task's."""


def step_info(earned, left_torque, right_torque, push=None) -> dict:
    """The info of a step (or a reset): the seven cost terms by name, their sum ``cost``, each wheel's applied
    torque (N·m) and the mechanical ``energy`` (J), from :func:`outcome`'s tuple ``earned``; with pushes on, the
    step's ``push_force_x`` and ``push_force_y`` (N, floor axes) from ``push``. Floats for one env, arrays for a
    batch."""
    info = dict(zip(INFO_KEYS, (*earned[:REWARD], left_torque, right_torque, earned[ENERGY]), strict=True))
    if push is not None:
        info["push_force_x"], info["push_force_y"] = push
    return info
