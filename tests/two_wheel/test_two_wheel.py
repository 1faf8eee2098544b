"""The two-wheeled model checked against two derivations that share none of its code: Lagrange's equations
with multipliers for the rolling constraints (sympy, in all six coordinates), and Newton–Euler on the three
bodies with the contact and joint forces as unknowns (numpy), both on machines whose tyres differ (the axle
tilted by the camber atan(δ/d)). Then energy, power, the reduction to the planar model step by step, the
mirror symmetry of a tyre mismatch, and the integrator's order."""

import math

import numpy as np
import pytest
import scipy.integrate
import sympy as sp

from segway_gym import SegwayParams
from segway_gym.sim import physics, two_wheel
from segway_gym.sim.two_wheel import TwoWheelParams

RNG = np.random.default_rng(2024)


def symmetric_params(rng) -> TwoWheelParams:
    return TwoWheelParams(
        wheel_mass=rng.uniform(0.5, 20), wheel_radius=rng.uniform(0.05, 0.4), wheel_inertia=rng.uniform(0.001, 1),
        wheel_diameter_inertia=rng.uniform(0.001, 1), track_width=rng.uniform(0.2, 1.0),
        body_mass=rng.uniform(1, 150), body_height=rng.uniform(0.1, 1.0), body_pitch_inertia=rng.uniform(0.01, 30),
        body_roll_inertia=rng.uniform(0.01, 30), body_yaw_inertia=rng.uniform(0.01, 10), gravity=rng.uniform(5, 15),
        max_torque=rng.uniform(1, 300), wheel_radius_difference=0.0)


def random_params(rng) -> TwoWheelParams:
    """A machine of random figures, its tyres different by up to 5 cm (or most of a small radius)."""
    p = symmetric_params(rng)
    return p.replace(wheel_radius_difference=rng.uniform(-1, 1) * min(0.05, 0.8 * p.wheel_radius))


def camber(p: TwoWheelParams) -> float:
    """α (rad): the axle's tilt on a level floor, the left side up when the left tyre is the larger."""
    return math.atan2(p.wheel_radius_difference, p.track_width)


def radii(p: TwoWheelParams) -> tuple[float, float]:
    return p.wheel_radius + p.wheel_radius_difference / 2, p.wheel_radius - p.wheel_radius_difference / 2


def random_case(rng):
    """A machine, a state, the two torques and a horizontal push (floor axes)."""
    state = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4), rng.uniform(-3, 3),
             rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-5, 5))
    return random_params(rng), state, rng.uniform(-200, 200, 2), rng.uniform(-300, 300, 2)


def rotation_z(angle):
    return sp.Matrix([[sp.cos(angle), -sp.sin(angle), 0], [sp.sin(angle), sp.cos(angle), 0], [0, 0, 1]])


def rotation_x(angle):
    return sp.Matrix([[1, 0, 0], [0, sp.cos(angle), -sp.sin(angle)], [0, sp.sin(angle), sp.cos(angle)]])


def rotation_y(angle):
    return sp.Matrix([[sp.cos(angle), 0, sp.sin(angle)], [0, 1, 0], [-sp.sin(angle), 0, sp.cos(angle)]])


def body_rates(rotation, t):
    """The angular velocity in the body's own axes, from R^T·dR/dt (a skew matrix)."""
    skew = sp.simplify(rotation.T * rotation.diff(t))
    return sp.Matrix([skew[2, 1], skew[0, 2], skew[1, 0]])


@pytest.fixture(scope="module")
def lagrange_with_multipliers():
    """M(q)·q̈ = f + Aᵀλ in q = (x, y, ψ, φ, θ_L, θ_R), with A·q̇ = 0 the rolling constraints taken from the
    contact points' velocities. Energies of the three bodies from their rotation matrices and positions. The
    axle is rolled by the camber α about the heading (tan α = (R_L − R_R)/d), each tyre touches the floor at
    the lowest point of its own circle."""
    t = sp.symbols("t")
    m_w, R_l, R_r, J_a, J_d, d, m_b, h, I_p, I_r, I_y, g = sp.symbols("m_w R_l R_r J_a J_d d m_b h I_p I_r I_y g",
                                                                       positive=True)
    alpha, tau_l, tau_r, F_x, F_y = sp.symbols("alpha tau_l tau_r F_x F_y", real=True)
    q = [sp.Function(name)(t) for name in ("x", "y", "psi", "phi", "theta_l", "theta_r")]
    x, y, psi, phi, theta_l, theta_r = q
    frame = rotation_z(psi) * rotation_x(alpha)  # the axle's frame: forward, along the axle, the wheels' up
    axle = sp.Matrix([x, y, (R_l + R_r) / 2 * sp.cos(alpha)])
    lateral = frame * sp.Matrix([0, 1, 0])
    up = sp.Matrix([0, 0, 1])
    wheel_up = frame * up
    body = frame * rotation_y(phi)
    centre = axle + h * body * up
    kinetic = m_b / 2 * centre.diff(t).dot(centre.diff(t))
    rates = body_rates(body, t)
    kinetic += (I_r * rates[0] ** 2 + I_p * rates[1] ** 2 + I_y * rates[2] ** 2) / 2
    contacts = []
    for side, theta, R in ((1, theta_l, R_l), (-1, theta_r, R_r)):
        hub = axle + side * d / 2 * lateral
        wheel = frame * rotation_y(theta)
        spin = body_rates(wheel, t)
        kinetic += m_w / 2 * hub.diff(t).dot(hub.diff(t)) + (J_d * spin[0] ** 2 + J_a * spin[1] ** 2
                                                             + J_d * spin[2] ** 2) / 2
        world_spin = wheel * spin
        contacts.append(hub.diff(t) + world_spin.cross(-R * wheel_up))
    potential = m_b * g * centre[2]
    lagrangian = kinetic - potential
    push = sp.Matrix([F_x, F_y, 0])
    forces = [push.dot(centre.diff(coordinate)) for coordinate in q]
    forces[3] += -(tau_l + tau_r)  # each motor turns the body back about the axle...
    forces[4] += tau_l  # ...and its wheel forwards
    forces[5] += tau_r
    forward = rotation_z(psi) * sp.Matrix([1, 0, 0])
    floor_lateral = rotation_z(psi) * sp.Matrix([0, 1, 0])
    constraints = [contacts[0].dot(forward), contacts[1].dot(forward), contacts[0].dot(floor_lateral)]

    speeds = sp.symbols("qd0:6")
    accelerations = sp.symbols("qdd0:6")
    positions = sp.symbols("q0:6")
    def plain(expression):
        expression = expression.subs({c.diff(t, 2): a for c, a in zip(q, accelerations, strict=True)})
        expression = expression.subs({c.diff(t): s for c, s in zip(q, speeds, strict=True)})
        return expression.subs(dict(zip(q, positions, strict=True)))

    equations = sp.Matrix([plain(sp.diff(lagrangian.diff(c.diff(t)), t) - lagrangian.diff(c) - f)
                           for c, f in zip(q, forces, strict=True)])
    mass = equations.jacobian(accelerations)
    rest = -equations.subs({a: 0 for a in accelerations})
    constraint_matrix = sp.Matrix([plain(c) for c in constraints]).jacobian(speeds)
    constraint_rates = sp.Matrix([plain(c.diff(t)) for c in constraints])
    drift = constraint_rates.subs({a: 0 for a in accelerations})
    symbols = (positions, speeds, tau_l, tau_r, F_x, F_y, m_w, R_l, R_r, alpha, J_a, J_d, d, m_b, h, I_p, I_r, I_y, g)
    return [sp.lambdify(symbols, matrix, "numpy") for matrix in (mass, rest, constraint_matrix, drift)]


def generalised(state, p: TwoWheelParams):
    """Positions and speeds in the six coordinates for a 7-state (the wheels' angles do not matter): each hub
    moves at v ∓ c·(d/2)·ψ̇, and its tyre's contact, R below it in the tilted wheel, must not slip."""
    x, y, heading, pitch, speed, yaw_rate, pitch_rate = state
    half = p.track_width / 2
    alpha = camber(p)
    left, right = radii(p)
    positions = (x, y, heading, pitch, 0.3, -1.1)
    speeds = (speed * math.cos(heading), speed * math.sin(heading), yaw_rate, pitch_rate,
              (speed - half * math.cos(alpha) * yaw_rate) / left - math.sin(alpha) * yaw_rate,
              (speed + half * math.cos(alpha) * yaw_rate) / right - math.sin(alpha) * yaw_rate)
    return positions, speeds


def test_accelerations_match_lagrange_with_multipliers(lagrange_with_multipliers):
    mass_fn, rest_fn, constraint_fn, drift_fn = lagrange_with_multipliers
    for _ in range(40):
        p, state, torques, push = random_case(RNG)
        positions, speeds = generalised(state, p)
        args = (positions, speeds, *torques, *push, p.wheel_mass, *radii(p), camber(p), p.wheel_inertia,
                p.wheel_diameter_inertia, p.track_width, p.body_mass, p.body_height, p.body_pitch_inertia,
                p.body_roll_inertia, p.body_yaw_inertia, p.gravity)
        mass = np.array(mass_fn(*args), dtype=float)
        rest = np.array(rest_fn(*args), dtype=float).reshape(6)
        constraint = np.array(constraint_fn(*args), dtype=float)
        drift = np.array(drift_fn(*args), dtype=float).reshape(3)
        assert np.abs(constraint @ np.array(speeds)).max() < 1e-9  # the state satisfies the constraints
        kkt = np.block([[mass, -constraint.T], [constraint, np.zeros((3, 3))]])
        solution = np.linalg.solve(kkt, np.concatenate([rest, -drift]))
        ddx, ddy, ddpsi, ddphi = solution[:4]
        heading = state[2]
        expected = (ddx * math.cos(heading) + ddy * math.sin(heading), ddpsi, ddphi)  # v̇: ψ̇·(lateral speed) = 0
        derivative = two_wheel.state_derivative(state, *torques, two_wheel.model(p), push_x=push[0], push_y=push[1])
        np.testing.assert_allclose(derivative[4:], expected, rtol=1e-8, atol=1e-8)


def skew_cross(vector):
    return np.array([[0, -vector[2], vector[1]], [vector[2], 0, -vector[0]], [-vector[1], vector[0], 0]])


def newton_euler_accelerations(state, torques, push, p: TwoWheelParams):
    """(v̇, ψ̈, φ̈) from Newton's and Euler's laws for the body and each wheel: 18 equations in the three
    accelerations and the forces of the floor on each wheel, of each wheel on the body at its hub, and the
    hub's moments across the axle; the coaxial hubs leave one of those forces undetermined, never the
    accelerations. The axle is tilted by the camber α: each tyre touches the floor R_i below its hub along the
    wheel's own up, and the wheels spin, and the body pitches, about the tilted axle."""
    _, _, heading, pitch, speed, yaw_rate, pitch_rate = state
    alpha = camber(p)
    radius = radii(p)
    forward = np.array([math.cos(heading), math.sin(heading), 0.0])
    floor_lateral = np.array([-math.sin(heading), math.cos(heading), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    axle = math.cos(alpha) * floor_lateral + math.sin(alpha) * up  # the left wheel's side, tilted up by α
    wheel_up = np.cross(forward, axle)
    frame = np.column_stack([forward, axle, wheel_up])
    body_up = math.sin(pitch) * forward + math.cos(pitch) * wheel_up
    body_forward = math.cos(pitch) * forward - math.sin(pitch) * wheel_up
    body_frame = np.column_stack([body_forward, axle, body_up])
    body_inertia = body_frame @ np.diag([p.body_roll_inertia, p.body_pitch_inertia, p.body_yaw_inertia]) @ body_frame.T
    wheel_inertia = frame @ np.diag([p.wheel_diameter_inertia, p.wheel_inertia, p.wheel_diameter_inertia]) @ frame.T
    half = p.track_width / 2
    hub_speeds = [speed - half * math.cos(alpha) * yaw_rate, speed + half * math.cos(alpha) * yaw_rate]
    # No slip where each tyre touches: hub velocity + ω × (−R·wheel_up) = 0, ω = ψ̇·up + θ̇·axle.
    spins = [hub_speeds[i] / radius[i] - math.sin(alpha) * yaw_rate for i in range(2)]
    omega_body = yaw_rate * up + pitch_rate * axle
    offset = p.body_height * body_up  # from the axle's midpoint to C

    def residuals(unknowns):
        speed_dot, yaw_acc, pitch_acc = unknowns[:3]
        floor = unknowns[3:9].reshape(2, 3)
        hub = unknowns[9:15].reshape(2, 3)  # force of wheel i on the body
        moment = unknowns[15:19].reshape(2, 2)  # moment of wheel i on the body, about forward and wheel_up
        axle_turn = np.cross(yaw_rate * up, axle)  # d(axle)/dt
        axle_acc = speed_dot * forward + speed * yaw_rate * floor_lateral
        alpha_body = yaw_acc * up + pitch_acc * axle + pitch_rate * axle_turn
        centre_acc = axle_acc + np.cross(alpha_body, offset) + np.cross(omega_body, np.cross(omega_body, offset))
        out = []
        gravity = np.array([0.0, 0.0, -p.gravity])
        body_force = p.body_mass * gravity + np.array([push[0], push[1], 0.0])
        body_moment = np.zeros(3)
        for i, side in enumerate((1.0, -1.0)):
            hub_point = side * half * axle  # from the axle's midpoint
            hub_acc = axle_acc + np.cross(yaw_acc * up, hub_point) + np.cross(yaw_rate * up,
                                                                              np.cross(yaw_rate * up, hub_point))
            spin_acc_i = ((speed_dot - side * half * math.cos(alpha) * yaw_acc) / radius[i]
                          - math.sin(alpha) * yaw_acc)
            omega_wheel = yaw_rate * up + spins[i] * axle
            alpha_wheel = yaw_acc * up + spin_acc_i * axle + spins[i] * axle_turn
            joint_moment = moment[i, 0] * forward + moment[i, 1] * wheel_up
            torque = torques[i] * axle
            # The wheel: the floor's force at its contact, the body's reaction at its hub.
            out.extend(p.wheel_mass * hub_acc - (p.wheel_mass * gravity + floor[i] - hub[i]))
            wheel_moment = torque - joint_moment + np.cross(-radius[i] * wheel_up, floor[i])
            out.extend(wheel_inertia @ alpha_wheel + np.cross(omega_wheel, wheel_inertia @ omega_wheel) - wheel_moment)
            body_force = body_force + hub[i]
            body_moment = body_moment + np.cross(hub_point - offset, hub[i]) - torque + joint_moment
        out.extend(p.body_mass * centre_acc - body_force)
        out.extend(body_inertia @ alpha_body + np.cross(omega_body, body_inertia @ omega_body) - body_moment)
        return np.array(out)

    constant = residuals(np.zeros(19))
    matrix = np.column_stack([residuals(np.eye(19)[k]) - constant for k in range(19)])
    solution, *_ = np.linalg.lstsq(matrix, -constant, rcond=None)
    assert np.abs(matrix @ solution + constant).max() < 1e-8 * max(1.0, np.abs(constant).max())  # consistent
    null = scipy.linalg.null_space(matrix)
    assert null.shape[1] == 1 and np.abs(null[:3]).max() < 1e-9  # only a hub force is left free
    return solution[:3]


def test_accelerations_match_newton_euler():
    for _ in range(40):
        p, state, torques, push = random_case(RNG)
        derivative = two_wheel.state_derivative(state, *torques, two_wheel.model(p), push_x=push[0], push_y=push[1])
        np.testing.assert_allclose(derivative[4:], newton_euler_accelerations(state, torques, push, p),
                                   rtol=1e-8, atol=1e-8)


def reduced_energy_derivative(state, machine):
    """The field that Lagrange's equations on the reduced energy T(φ, v, ψ̇, φ̇) give: the same, less the two
    terms that couple the speed and the yaw through the body's lean (m_b·h·ψ̇²·sin φ in f_v, −m_b·h·sin φ·ψ̇·v in
    f_ψ)."""
    _, _, heading, pitch, speed, yaw_rate, pitch_rate = state
    m_vv, m_vphi, m_phiphi, m_psipsi, m_vpsi, m_psiphi, f_v, f_psi, f_phi = two_wheel.equations_of_motion(
        math.sin(pitch), math.cos(pitch), speed, yaw_rate, pitch_rate, 0.0, 0.0, 0.0, 0.0, machine)
    assert m_vpsi == m_psiphi == 0.0  # equal tyres: the yaw row stands alone
    coupling = machine.sagittal.coupling * math.sin(pitch)
    f_v -= coupling * yaw_rate * yaw_rate
    f_psi += coupling * yaw_rate * speed
    speed_dot, pitch_acc = np.linalg.solve([[m_vv, m_vphi], [m_vphi, m_phiphi]], [f_v, f_phi])
    return (speed * math.cos(heading), speed * math.sin(heading), yaw_rate, pitch_rate, speed_dot,
            f_psi / m_psipsi, pitch_acc)


def test_an_energy_check_cannot_see_the_terms_that_reduced_energy_lagrange_drops():
    # Both fields conserve energy, since the dropped terms do no work; they still move the machine differently,
    # which the multiplier and Newton–Euler checks above catch and an energy check cannot.
    machine = two_wheel.model(TwoWheelParams())
    start = (0.0, 0.0, 0.0, math.pi - 0.6, 1.0, 1.0, 0.3)
    ends = []
    fields = (lambda s: two_wheel.state_derivative(s, 0.0, 0.0, machine),
              lambda s: reduced_energy_derivative(s, machine))
    for field in fields:
        solution = scipy.integrate.solve_ivp(lambda _, s, f=field: f(tuple(s)), (0, 5.0), start, method="DOP853",
                                             rtol=1e-11, atol=1e-11, dense_output=True)
        energies = [two_wheel.mechanical_energy(tuple(s), machine) for s in solution.sol(np.linspace(0, 5, 50)).T]
        assert np.ptp(energies) < 1e-6 * np.abs(energies).max()
        ends.append(solution.y[:, -1])
    assert np.abs(ends[0][5] - ends[1][5]) > 0.05  # the yaw rates part


def trajectory(state, p: TwoWheelParams, steps, dt=0.01, torques=(0.0, 0.0)):
    machine = two_wheel.model(p)
    states = [state]
    for _ in range(steps):
        state = two_wheel.integrate(state, *torques, dt, 1, machine)
        states.append(state)
    return states


def test_energy_is_conserved_without_torque():
    # Hanging below the axle, swinging, rolling and spinning: every term of M and f is at work.
    p = TwoWheelParams()
    states = trajectory((0.0, 0.0, 0.3, math.pi - 0.8, 0.5, 1.5, 0.4), p, 1000)
    machine = two_wheel.model(p)
    energies = np.array([two_wheel.mechanical_energy(s, machine) for s in states])
    assert np.abs(energies - energies[0]).max() / np.abs(energies).max() < 1e-6
    assert np.ptp([s[3] for s in states]) > 1.0 and np.ptp([s[5] for s in states]) > 0.1  # it swung and yawed


def test_power_balance_with_torques_and_pushes():
    """dE/dt along the exact vector field = the motors' power + the push's power at C."""
    for _ in range(40):
        p, state, torques, push = random_case(RNG)
        machine = two_wheel.model(p)
        derivative = np.array(two_wheel.state_derivative(state, *torques, machine, push_x=push[0], push_y=push[1]))
        eps = 1e-6
        ahead = two_wheel.mechanical_energy(tuple(np.array(state) + eps * derivative), machine)
        behind = two_wheel.mechanical_energy(tuple(np.array(state) - eps * derivative), machine)
        _, _, heading, pitch, speed, yaw_rate, pitch_rate = state
        forward = np.array([math.cos(heading), math.sin(heading)])
        lateral = np.array([-math.sin(heading), math.cos(heading)])
        # C's horizontal velocity: the body turns about the tilted axle at φ̇ + sin α·ψ̇, and yaws with ψ̇.
        tilt = math.sin(camber(p))
        centre_velocity = ((speed + p.body_height * (pitch_rate + tilt * yaw_rate) * math.cos(pitch)) * forward
                           + p.body_height * (yaw_rate + tilt * pitch_rate) * math.sin(pitch) * lateral)
        expected = two_wheel.motor_power(state, *torques, machine) + float(np.dot(push, centre_velocity))
        assert (ahead - behind) / (2 * eps) == pytest.approx(expected, rel=1e-6, abs=1e-5)


def test_equal_torques_without_yaw_are_the_planar_model_step_by_step():
    p = TwoWheelParams()
    assert p.planar() == SegwayParams()  # the default maps onto Segway-v0's machine
    machine, planar = two_wheel.model(p), physics.model(p.planar())
    for heading in (0.0, 0.7, -2.5):
        state = (1.0, -2.0, heading, 0.08, 0.3, 0.0, -0.2)
        flat = (0.0, 0.08, 0.3, -0.2)
        for step in range(500):
            u = 150.0 * math.sin(0.05 * step)  # the planar motor's torque; each wheel gets half
            state = two_wheel.integrate(state, u / 2, u / 2, 0.01, 1, machine)
            flat = physics.integrate(flat, u, 0.01, 1, planar)
            travelled = (state[0] - 1.0) * math.cos(heading) + (state[1] + 2.0) * math.sin(heading)
            np.testing.assert_allclose([travelled, state[3], state[4], state[6]], flat, rtol=0, atol=1e-9)
            assert state[2] == heading and state[5] == 0.0  # it never turns


def test_fourth_order_convergence():
    p = TwoWheelParams()
    machine = two_wheel.model(p)
    start = (0.0, 0.0, 0.0, math.pi - 0.5, 1.0, 0.8, -0.5)  # swinging below the axle while turning

    def field(_, s):
        return two_wheel.state_derivative(tuple(s), 20.0, -15.0, machine)

    reference = scipy.integrate.solve_ivp(field, (0, 1.0), start, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for steps in (50, 100, 200, 400):
        state = start
        for _ in range(steps):
            state = two_wheel.rk4_step(state, 20.0, -15.0, 1.0 / steps, machine)
        errors.append(np.abs(np.array(state) - reference).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.85), orders


def test_float_and_array_paths_agree():
    p = TwoWheelParams()
    machine = two_wheel.model(p)
    states = RNG.uniform(-1, 1, size=(7, 50))
    left, right = RNG.uniform(-100, 100, (2, 50))
    batch = two_wheel.rk4_step(tuple(states), left, right, 0.01, machine, np.sin, np.cos)
    for i in range(50):
        single = two_wheel.rk4_step(tuple(float(v) for v in states[:, i]), float(left[i]), float(right[i]), 0.01,
                                    machine)
        np.testing.assert_allclose([b[i] for b in batch], single, rtol=0, atol=1e-12)


def test_a_torque_difference_turns_it_the_right_way():
    # More torque on the right wheel drives the right side forward: the machine turns left (ψ grows).
    p = TwoWheelParams()
    state = trajectory((0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), p, 50, torques=(-10.0, 10.0))[-1]
    assert state[5] > 0 and state[2] > 0
    assert abs(state[3]) < 1e-12  # opposite torques do not pitch the body


def test_parameters_are_validated_by_name():
    with pytest.raises(ValueError, match="TwoWheelParams.body_height"):
        TwoWheelParams(body_height=-1)
    with pytest.raises(ValueError, match="unknown TwoWheelParams field"):
        TwoWheelParams().replace(height=1.0)


# The robust models: lagging motors and machines drawn per env --------------------------------------------


def test_lagging_motors_match_an_independent_integrator():
    """Each applied torque as a state of its own, dτ/dt = (command - τ)/T, with the mechanics in one 9-state ODE
    (DOP853): the exact lag profile in each RK4 stage gives the same trajectory to RK4's accuracy."""
    p = random_params(RNG)
    machine = two_wheel.model(p)
    time_constant, dt = 0.03, 0.01
    commands = [(RNG.uniform(-1, 1) * p.max_torque, RNG.uniform(-1, 1) * p.max_torque) for _ in range(40)]
    state, torques = (0.0, 0.0, 0.3, 0.05, 0.4, -0.2, 0.1), (5.0, -3.0)
    exact = np.array(state + torques)
    for left_command, right_command in commands:
        state, *torques = two_wheel.integrate_lagged(state, *torques, left_command, right_command, time_constant,
                                                     dt, 2, machine, push_x=30.0, push_y=-20.0)

        def field(_, s, left=left_command, right=right_command):
            mechanics = two_wheel.state_derivative(tuple(s[:7]), s[7], s[8], machine, push_x=30.0, push_y=-20.0)
            return [*mechanics, (left - s[7]) / time_constant, (right - s[8]) / time_constant]

        exact = scipy.integrate.solve_ivp(field, (0, dt), exact, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        np.testing.assert_allclose([*state, *torques], exact, rtol=0, atol=1e-6)
    assert abs(state[5]) > 1e-3  # the different commands turned it: the yaw row took part


def test_lagging_motors_with_equal_commands_are_the_planar_lagging_motor():
    p = TwoWheelParams()
    machine, planar = two_wheel.model(p), physics.model(p.planar())
    state, torques = (0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0), (0.0, 0.0)
    flat, torque = (0.0, 0.05, 0.0, 0.0), 0.0
    for step in range(300):
        u = 150.0 * math.sin(0.05 * step)
        state, *torques = two_wheel.integrate_lagged(state, *torques, u / 2, u / 2, 0.02, 0.01, 1, machine)
        *flat, torque = physics.integrate_lagged(flat, torque, u, 0.02, 0.01, 1, planar)
        np.testing.assert_allclose([state[0], state[3], state[4], state[6], sum(torques)], [*flat, torque],
                                   rtol=0, atol=1e-9)


def test_a_batch_of_machines_is_each_machine():
    """model() of arrays (one machine per env, as drawn from param_ranges) gives each machine's own motion."""
    machines = [random_params(RNG) for _ in range(6)]
    arrays = two_wheel.TwoWheelParamsTuple(*np.array([[getattr(m, f) for f in two_wheel.TWO_WHEEL_FIELDS]
                                                       for m in machines]).T)
    states = RNG.uniform(-1, 1, size=(7, 6))
    left, right = RNG.uniform(-50, 50, (2, 6))
    batch = two_wheel.rk4_step(tuple(states), left, right, 0.01, two_wheel.model(arrays), np.sin, np.cos)
    for i, machine in enumerate(machines):
        single = two_wheel.rk4_step(tuple(states[:, i]), left[i], right[i], 0.01, two_wheel.model(machine))
        np.testing.assert_allclose([b[i] for b in batch], single, rtol=0, atol=1e-12)


# A tyre mismatch ---------------------------------------------------------------------------------------------


def mirrored(state):
    """The state seen in a mirror along the heading's axis: left and right swap (y, ψ and ψ̇ change sign)."""
    x, y, heading, pitch, speed, yaw_rate, pitch_rate = state
    return (x, -y, -heading, pitch, speed, -yaw_rate, pitch_rate)


def test_a_tyre_mismatch_mirrors_exactly():
    """Swapping which tyre is the larger, and the torques and the push's side with it, is the mirror image of the
    motion: a wrong sign in any camber or radius term would break it."""
    p = random_params(RNG).replace(wheel_radius_difference=0.01)
    machine, mirror = two_wheel.model(p), two_wheel.model(p.replace(wheel_radius_difference=-0.01))
    state = (0.5, 0.2, 0.4, 0.1, 0.8, 0.3, -0.2)
    image = mirrored(state)
    for step in range(300):
        left, right = 30.0 * math.sin(0.05 * step), 20.0 * math.cos(0.03 * step)
        state = two_wheel.integrate(state, left, right, 0.01, 1, machine, push_x=15.0, push_y=-25.0)
        image = two_wheel.integrate(image, right, left, 0.01, 1, mirror, push_x=15.0, push_y=25.0)
        np.testing.assert_allclose(mirrored(state), image, rtol=0, atol=1e-10)


def yaw_after_speeding_up(difference: float) -> float:
    """The yaw rate (rad/s) of the default machine with tyres ``difference`` apart after 3 s of speeding up from
    rest to 1 m/s, balanced by a feedback that gives both wheels the same torque (``bench/tyre_drift.py``)."""
    machine = two_wheel.model(TwoWheelParams(wheel_radius_difference=difference))
    state = (0.0,) * 7
    for _ in range(300):
        torque = 300.0 * state[3] + 60.0 * state[6] + 40.0 * (state[4] - 1.0)
        state = two_wheel.integrate(state, torque, torque, 0.01, 1, machine)
    assert abs(state[4] - 1.0) < 0.01 and abs(state[3]) < 0.01  # it got there, upright
    return state[5]


def test_equal_torques_turn_a_machine_whose_tyres_differ():
    """The body, tilted with the axle, carries its centre of gravity h·sin α to the side of the smaller tyre;
    as the machine speeds up that side lags, and the machine turns towards it (right for δ > 0): in proportion
    to δ for small δ. Equal tyres do not turn at all."""
    assert yaw_after_speeding_up(0.0) == 0.0
    small, large = yaw_after_speeding_up(0.002), yaw_after_speeding_up(0.004)
    assert large < -0.01  # right, towards the smaller right tyre
    assert abs(2 * small - large) < 0.02 * abs(large)


def test_energy_is_conserved_without_torque_on_unequal_tyres():
    # 2 cm, a camber of 2.2°: RK4's own drift is then 1e-6 of the energy at dt = 0.01 s (it shrinks as dt⁵: the
    # field conserves it), so half that step.
    p = TwoWheelParams(wheel_radius_difference=0.02)
    states = trajectory((0.0, 0.0, 0.3, math.pi - 0.8, 0.5, 1.5, 0.4), p, 2000, dt=0.005)
    machine = two_wheel.model(p)
    energies = np.array([two_wheel.mechanical_energy(s, machine) for s in states])
    assert np.abs(energies - energies[0]).max() / np.abs(energies).max() < 1e-6
    assert np.ptp([s[5] for s in states]) > 0.1


def test_the_tyre_mismatch_is_validated_by_name():
    assert TwoWheelParams(wheel_radius_difference=-0.01).wheel_radius_difference == -0.01  # signed
    with pytest.raises(ValueError, match=r"TwoWheelParams.wheel_radius_difference must be a finite number in \[-0.05"):
        TwoWheelParams(wheel_radius_difference=0.2)
    with pytest.raises(ValueError, match="wheel_radius_difference must be less than wheel_radius"):
        TwoWheelParams(wheel_radius=0.04, wheel_radius_difference=0.045)
