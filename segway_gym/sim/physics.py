"""The Segway's equations of motion as pure functions (eq. 1.28 of the model, ``docs/physics.md``).

State ``(x, phi, x_dot, phi_dot)``: wheel position (m), body tilt from the
upright (rad, positive leans towards +x) and their rates. Inputs: the motor
torque ``u`` in N·m, which acts with +u/R on x and -u on phi (eq. 1.19), and an
optional horizontal ``force`` F in N on the body at its centre of gravity C (a
push), whose generalised forces by virtual work are F·[1, l/2·cos(phi)].

Every dynamics function takes the machine as its :class:`Model`: the
coefficients of eq. 1.28, which depend on the machine alone, computed once by
:func:`model` from a :class:`~segway_gym.sim.params.SegwayParams` (or anything
with its field names; arrays give one machine per env). An RK4 step then does
no arithmetic that depends on the machine only, whoever calls it.

Every function here is plain arithmetic plus the ``sin``/``cos`` it is handed,
so one formula serves three callers:

* Python floats with ``math.sin``/``math.cos`` (the default): the fast path of
  the single environment, with no numpy call overhead;
* numpy arrays of many states with ``numpy.sin``/``numpy.cos``;
* compiled loops: :mod:`segway_gym.envs.planar.kernels` hands these same functions to numba.

States are 4-tuples (or any 4-sequence) whose items are floats or equally
shaped arrays.

>>> from segway_gym import SegwayParams
>>> segway = model(SegwayParams())
>>> start = (0.0, 0.05, 0.0, 0.0)            # tilted 0.05 rad, at rest
>>> x, phi, x_dot, phi_dot = integrate(start, 0.0, 0.01, 1, segway)
>>> phi > 0.05 and phi_dot > 0               # without torque it falls further
True
"""

from __future__ import annotations

import math
from typing import NamedTuple


class Model(NamedTuple):
    """The coefficients of eq. 1.28 for one machine (floats, or arrays for a batch of machines)."""

    m_xx: float
    """m + M + I/R² (kg): M(q)'s x entry."""
    m_phiphi: float
    """m·l²/4 + theta (kg·m²): M(q)'s phi entry."""
    coupling: float
    """m·l/2 (kg·m): M(q)'s off-diagonal entry is coupling·cos(phi), f_x's centrifugal term
    coupling·phi_dot²·sin(phi)."""
    gravity_moment: float
    """m·g·l/2 (N·m): f_phi's gravity term is gravity_moment·sin(phi); U = gravity_moment·cos(phi)."""
    inverse_radius: float
    """1/R (1/m): the torque acts with u/R on x."""
    half_length: float
    """l/2 (m): the height of C above the axle, the lever of a push on phi."""


def model(params) -> Model:
    """The :class:`Model` of ``params`` (a SegwayParams, a ParamsTuple, or arrays of machines)."""
    half_length = 0.5 * params.body_length
    coupling = params.body_mass * half_length
    radius = params.wheel_radius
    return Model(
        m_xx=params.body_mass + params.wheel_mass + params.wheel_inertia / (radius * radius),
        m_phiphi=coupling * half_length + params.body_inertia,
        coupling=coupling,
        gravity_moment=coupling * params.gravity,
        inverse_radius=1.0 / radius,
        half_length=half_length,
    )


def mass_matrix(phi, segway, cos=math.cos):
    """M(q) of eq. 1.28 as its entries ``(m_xx, m_xphi, m_phiphi)`` (symmetric).

    m_xx = m + M + I/R², m_xphi = m·l/2·cos(phi), m_phiphi = m·l²/4 + theta.
    """
    return segway.m_xx, segway.coupling * cos(phi), segway.m_phiphi


def equations_of_motion(sin_phi, cos_phi, phi_dot, torque, force, segway):
    """M(q) and f(q, q_dot, u) of eq. 1.28, push included: ``(m_xx, m_xphi, m_phiphi, f_x, f_phi)``.

    f_x = u/R + m·l/2·phi_dot²·sin(phi) + F, f_phi = -u + m·g·l/2·sin(phi) + F·l/2·cos(phi), where F·[1, l/2·cos(phi)]
    are a push's generalised forces. One function from sin(phi) and cos(phi), so that :func:`accelerations`
    computes each once: this is the hot path of the single env.
    """
    coupling = segway.coupling
    f_x = torque * segway.inverse_radius + coupling * sin_phi * phi_dot * phi_dot + force
    f_phi = -torque + segway.gravity_moment * sin_phi + force * segway.half_length * cos_phi
    return segway.m_xx, coupling * cos_phi, segway.m_phiphi, f_x, f_phi


def accelerations(phi, phi_dot, torque, segway, sin=math.sin, cos=math.cos, force=0.0):
    """``(x_ddot, phi_ddot) = M(q)^-1 f(q, q_dot, u)`` (eq. 1.29), by Cramer's rule.

    The 2x2 solve is written out so that it works element-wise on arrays; det M
    is positive for every phi (M is a positive definite kinetic-energy metric).
    """
    m_xx, m_xphi, m_phiphi, f_x, f_phi = equations_of_motion(sin(phi), cos(phi), phi_dot, torque, force, segway)
    return solve_mass_matrix(m_xx, m_xphi, m_phiphi, f_x, f_phi)  # spelled out: numba inlines no *args call


def solve_mass_matrix(m_xx, m_xphi, m_phiphi, f_x, f_phi):
    """``M⁻¹·f`` for the symmetric 2×2 ``M = [[m_xx, m_xphi], [m_xphi, m_phiphi]]``, by Cramer's rule, element-wise;
    the two-wheeled model's forward and pitch rows are solved by it too."""
    inverse_det = 1.0 / (m_xx * m_phiphi - m_xphi * m_xphi)
    return (m_phiphi * f_x - m_xphi * f_phi) * inverse_det, (m_xx * f_phi - m_xphi * f_x) * inverse_det


def state_derivative(state, torque, segway, sin=math.sin, cos=math.cos, force=0.0):
    """d/dt of ``(x, phi, x_dot, phi_dot)`` under a torque (N·m) and a push force (N)."""
    _, phi, x_dot, phi_dot = state
    x_ddot, phi_ddot = accelerations(phi, phi_dot, torque, segway, sin, cos, force)
    return x_dot, phi_dot, x_ddot, phi_ddot


def rk4_step(state, torque, dt, segway, sin=math.sin, cos=math.cos, force=0.0,
             torque_mid=None, torque_end=None):
    """One classic fourth-order Runge-Kutta step of length ``dt`` (s).

    The torque is held over the step (``torque``), or, given ``torque_mid`` and
    ``torque_end``, a known function of time sampled at RK4's stage times: its
    values at the start, the middle and the end of the step (a lagging motor,
    :func:`lag_profile`). The push ``force`` is held.
    """
    # No argument is reassigned: numba would type a None-or-float variable as Optional, and check it in the loop.
    if torque_mid is None:
        return rk4_stages(state, torque, torque, torque, force, dt, segway, sin, cos)
    return rk4_stages(state, torque, torque_mid, torque_end, force, dt, segway, sin, cos)


def rk4_stages(state, torque_start, torque_mid, torque_end, force, dt, segway, sin, cos):
    """The four stages of :func:`rk4_step`, with the torque at the start, middle and end of the step."""
    x, phi, x_dot, phi_dot = state
    half = 0.5 * dt
    # Stages unpacked into locals: the scalar path is dominated by interpreter overhead.
    a1, b1, c1, d1 = state_derivative(state, torque_start, segway, sin, cos, force)
    a2, b2, c2, d2 = state_derivative(
        (x + half * a1, phi + half * b1, x_dot + half * c1, phi_dot + half * d1), torque_mid, segway, sin, cos, force
    )
    a3, b3, c3, d3 = state_derivative(
        (x + half * a2, phi + half * b2, x_dot + half * c2, phi_dot + half * d2), torque_mid, segway, sin, cos, force
    )
    a4, b4, c4, d4 = state_derivative(
        (x + dt * a3, phi + dt * b3, x_dot + dt * c3, phi_dot + dt * d3), torque_end, segway, sin, cos, force
    )
    sixth = dt / 6.0
    return (
        x + sixth * (a1 + 2.0 * (a2 + a3) + a4),
        phi + sixth * (b1 + 2.0 * (b2 + b3) + b4),
        x_dot + sixth * (c1 + 2.0 * (c2 + c3) + c4),
        phi_dot + sixth * (d1 + 2.0 * (d2 + d3) + d4),
    )


def integrate(state, torque, dt, substeps, segway, sin=math.sin, cos=math.cos, force=0.0):
    """Advance ``dt`` seconds in ``substeps`` equal RK4 steps, torque and force held (zero-order hold)."""
    if substeps == 1:
        return rk4_stages(state, torque, torque, torque, force, dt, segway, sin, cos)
    h = dt / substeps
    for _ in range(substeps):
        state = rk4_stages(state, torque, torque, torque, force, h, segway, sin, cos)
    return state


def lag_profile(torque, command, time_constant, duration):
    """A first-order motor's torque at 0, duration/2 and duration under a held command.

    du/dt = (command - u)/time_constant has the exact solution
    u(t) = command + (torque - command)·exp(-t/time_constant); ``time_constant`` is
    a positive scalar (s), ``torque`` and ``command`` (N·m) floats or arrays.
    """
    decay_half = math.exp(-0.5 * duration / time_constant)
    offset = torque - command
    return torque, command + offset * decay_half, command + offset * (decay_half * decay_half)


def integrate_lagged(state, torque, command, time_constant, dt, substeps, segway, sin=math.sin, cos=math.cos,
                     force=0.0):
    """Advance ``dt`` seconds with a motor that lags its command: ``(x, phi, x_dot, phi_dot, torque)`` at the end.

    The applied ``torque`` (N·m) is a fifth state: it relaxes towards the held
    ``command`` with ``time_constant`` (s, > 0), exactly (:func:`lag_profile`),
    and each RK4 stage of the mechanics sees its value at that stage's time.
    (A flat 5-tuple: numba's array analysis trips on a tuple of tuples from inlined code.)
    """
    h = dt / substeps
    for _ in range(substeps):
        start, mid, end = lag_profile(torque, command, time_constant, h)
        state = rk4_stages(state, start, mid, end, force, h, segway, sin, cos)
        torque = end
    return state[0], state[1], state[2], state[3], torque


def kinetic_energy(state, segway, cos=math.cos):
    """T = 1/2 q_dot^T M(q) q_dot (J): wheel (1.5) plus bar with its mass m (1.10 corrected)."""
    _, phi, x_dot, phi_dot = state
    m_xx, m_xphi, m_phiphi = mass_matrix(phi, segway, cos)
    return 0.5 * (m_xx * x_dot * x_dot + 2.0 * m_xphi * x_dot * phi_dot + m_phiphi * phi_dot * phi_dot)


def potential_energy(state, segway, cos=math.cos):
    """U = m·g·l/2·cos(phi) (J), zero at the axle height (eqs. 1.6 and 1.11)."""
    return segway.gravity_moment * cos(state[1])


def mechanical_energy(state, segway, cos=math.cos):
    """T + U (J). With torque u its rate is the motor power u·(x_dot/R - phi_dot)."""
    return kinetic_energy(state, segway, cos) + potential_energy(state, segway, cos)


def motor_power(state, torque, segway):
    """Power (W) the torque puts into the system: Q·q_dot = u·(x_dot/R - phi_dot)."""
    return torque * (state[2] * segway.inverse_radius - state[3])


def linearization(params):
    """``(A, B)`` of d(state)/dt ≈ A·state + B·u about the upright, analytically, for a SegwayParams.

    At phi = 0 (cos = 1, sin ≈ phi, phi_dot² ≈ 0): M0·[x_ddot, phi_ddot] =
    [u/R, -u + m·g·l/2·phi], so the phi column and the u column of the lower rows
    are M0^-1 applied to [0, m·g·l/2] and [1/R, -1]. B is per N·m of torque.
    """
    import numpy as np

    segway = model(params)
    m_xx, m_xphi, m_phiphi = mass_matrix(0.0, segway)
    inverse = np.linalg.inv(np.array([[m_xx, m_xphi], [m_xphi, m_phiphi]]))
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2:, 1] = inverse @ np.array([0.0, segway.gravity_moment])
    b = np.zeros((4, 1))
    b[2:, 0] = inverse @ np.array([segway.inverse_radius, -1.0])
    return a, b


def unstable_eigenvalue(params):
    """The upright's one positive real eigenvalue (1/s) for a SegwayParams: sqrt(m·g·l/2 · m_xx / det M0)."""
    segway = model(params)
    m_xx, m_xphi, m_phiphi = mass_matrix(0.0, segway)
    return math.sqrt(segway.gravity_moment * m_xx / (m_xx * m_phiphi - m_xphi * m_xphi))
