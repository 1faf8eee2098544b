"""The Segway's equations of motion as pure functions (eq. 1.28 of the seed).

State ``(x, phi, x_dot, phi_dot)``: wheel position (m), body tilt from the
upright (rad, positive leans towards +x) and their rates. Input: the motor
torque ``u`` in N·m, which acts with +u/R on x and -u on phi (eq. 1.19).

Every function here is plain arithmetic plus the ``sin``/``cos`` it is handed,
so one formula serves three callers:

* Python floats with ``math.sin``/``math.cos`` (the default): the fast path of
  the single environment, with no numpy call overhead;
* numpy arrays of many states with ``numpy.sin``/``numpy.cos``;
* compiled loops: :mod:`segway_gym.envs.kernels` hands these same functions to numba.

``params`` is a :class:`~segway_gym.sim.params.SegwayParams` (or anything with the
same attribute names). States are 4-tuples (or any 4-sequence) whose items are
floats or equally shaped arrays.
"""

from __future__ import annotations

import math


def mass_matrix(phi, params, cos=math.cos):
    """M(q) of eq. 1.28 as its entries ``(m_xx, m_xphi, m_phiphi)`` (symmetric).

    m_xx = m + M + I/R², m_xphi = m·l/2·cos(phi), m_phiphi = m·l²/4 + theta.
    """
    body_mass = params.body_mass
    half_length = 0.5 * params.body_length
    m_xx = body_mass + params.wheel_mass + params.wheel_inertia / (params.wheel_radius * params.wheel_radius)
    m_xphi = body_mass * half_length * cos(phi)
    m_phiphi = body_mass * half_length * half_length + params.body_inertia
    return m_xx, m_xphi, m_phiphi


def forcing(phi, phi_dot, torque, params, sin=math.sin):
    """f(q, q_dot, u) of eq. 1.28 as ``(f_x, f_phi)``.

    f_x = u/R + m·l/2·phi_dot²·sin(phi), f_phi = -u + m·g·l/2·sin(phi).
    """
    mass_half_length_sin = params.body_mass * 0.5 * params.body_length * sin(phi)
    f_x = torque / params.wheel_radius + mass_half_length_sin * phi_dot * phi_dot
    f_phi = -torque + params.gravity * mass_half_length_sin
    return f_x, f_phi


def accelerations(phi, phi_dot, torque, params, sin=math.sin, cos=math.cos):
    """``(x_ddot, phi_ddot) = M(q)^-1 f(q, q_dot, u)`` (eq. 1.29), by Cramer's rule.

    The 2x2 solve is written out so that it works element-wise on arrays; det M
    is positive for every phi (M is a positive definite kinetic-energy metric).
    """
    m_xx, m_xphi, m_phiphi = mass_matrix(phi, params, cos)
    f_x, f_phi = forcing(phi, phi_dot, torque, params, sin)
    det = m_xx * m_phiphi - m_xphi * m_xphi
    x_ddot = (m_phiphi * f_x - m_xphi * f_phi) / det
    phi_ddot = (m_xx * f_phi - m_xphi * f_x) / det
    return x_ddot, phi_ddot


def state_derivative(state, torque, params, sin=math.sin, cos=math.cos):
    """d/dt of ``(x, phi, x_dot, phi_dot)`` under a constant torque (N·m)."""
    _, phi, x_dot, phi_dot = state
    x_ddot, phi_ddot = accelerations(phi, phi_dot, torque, params, sin, cos)
    return x_dot, phi_dot, x_ddot, phi_ddot


def rk4_step(state, torque, dt, params, sin=math.sin, cos=math.cos):
    """One classic fourth-order Runge-Kutta step of length ``dt`` (s), torque held."""
    x, phi, x_dot, phi_dot = state
    half = 0.5 * dt
    # Stages unpacked into locals: the scalar path is dominated by interpreter overhead.
    a1, b1, c1, d1 = state_derivative(state, torque, params, sin, cos)
    a2, b2, c2, d2 = state_derivative(
        (x + half * a1, phi + half * b1, x_dot + half * c1, phi_dot + half * d1), torque, params, sin, cos
    )
    a3, b3, c3, d3 = state_derivative(
        (x + half * a2, phi + half * b2, x_dot + half * c2, phi_dot + half * d2), torque, params, sin, cos
    )
    a4, b4, c4, d4 = state_derivative(
        (x + dt * a3, phi + dt * b3, x_dot + dt * c3, phi_dot + dt * d3), torque, params, sin, cos
    )
    sixth = dt / 6.0
    return (
        x + sixth * (a1 + 2.0 * (a2 + a3) + a4),
        phi + sixth * (b1 + 2.0 * (b2 + b3) + b4),
        x_dot + sixth * (c1 + 2.0 * (c2 + c3) + c4),
        phi_dot + sixth * (d1 + 2.0 * (d2 + d3) + d4),
    )


def integrate(state, torque, dt, substeps, params, sin=math.sin, cos=math.cos):
    """Advance ``dt`` seconds in ``substeps`` equal RK4 steps, torque held (zero-order hold)."""
    if substeps == 1:
        return rk4_step(state, torque, dt, params, sin, cos)
    h = dt / substeps
    for _ in range(substeps):
        state = rk4_step(state, torque, h, params, sin, cos)
    return state


def kinetic_energy(state, params, cos=math.cos):
    """T = 1/2 q_dot^T M(q) q_dot (J): wheel (1.5) plus bar with its mass m (1.10 corrected)."""
    _, phi, x_dot, phi_dot = state
    m_xx, m_xphi, m_phiphi = mass_matrix(phi, params, cos)
    return 0.5 * (m_xx * x_dot * x_dot + 2.0 * m_xphi * x_dot * phi_dot + m_phiphi * phi_dot * phi_dot)


def potential_energy(state, params, cos=math.cos):
    """U = m·g·l/2·cos(phi) (J), zero at the axle height (eqs. 1.6 and 1.11)."""
    return params.body_mass * params.gravity * 0.5 * params.body_length * cos(state[1])


def mechanical_energy(state, params, cos=math.cos):
    """T + U (J). With torque u its rate is the motor power u·(x_dot/R - phi_dot)."""
    return kinetic_energy(state, params, cos) + potential_energy(state, params, cos)


def motor_power(state, torque, params):
    """Power (W) the torque puts into the system: Q·q_dot = u·(x_dot/R - phi_dot)."""
    return torque * (state[2] / params.wheel_radius - state[3])


def linearization(params):
    """``(A, B)`` of d(state)/dt ≈ A·state + B·u about the upright, analytically.

    At phi = 0 (cos = 1, sin ≈ phi, phi_dot² ≈ 0): M0·[x_ddot, phi_ddot] =
    [u/R, -u + m·g·l/2·phi], so the phi column and the u column of the lower rows
    are M0^-1 applied to [0, m·g·l/2] and [1/R, -1]. B is per N·m of torque.
    """
    import numpy as np

    m_xx, m_xphi, m_phiphi = mass_matrix(0.0, params)
    gravity_stiffness = params.body_mass * params.gravity * 0.5 * params.body_length
    inverse = np.linalg.inv(np.array([[m_xx, m_xphi], [m_xphi, m_phiphi]]))
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2:, 1] = inverse @ np.array([0.0, gravity_stiffness])
    b = np.zeros((4, 1))
    b[2:, 0] = inverse @ np.array([1.0 / params.wheel_radius, -1.0])
    return a, b


def unstable_eigenvalue(params):
    """The upright's one positive real eigenvalue (1/s): sqrt(m·g·l/2 · m_xx / det M0)."""
    m_xx, m_xphi, m_phiphi = mass_matrix(0.0, params)
    gravity_stiffness = params.body_mass * params.gravity * 0.5 * params.body_length
    return math.sqrt(gravity_stiffness * m_xx / (m_xx * m_phiphi - m_xphi * m_xphi))
