"""The physics checked against references that do not share its code."""

import math

import numpy as np
import pytest
import scipy.integrate
import sympy as sp

from segway_gym import SegwayParams
from segway_gym.sim import physics

RNG = np.random.default_rng(1234)


def random_params(rng) -> SegwayParams:
    return SegwayParams(
        wheel_mass=rng.uniform(0.5, 20), wheel_radius=rng.uniform(0.05, 0.4),
        wheel_inertia=rng.uniform(0.001, 1.0), body_mass=rng.uniform(1, 150),
        body_length=rng.uniform(0.2, 2.0), body_inertia=rng.uniform(0.01, 30),
        gravity=rng.uniform(5, 15), max_torque=rng.uniform(1, 300),
    )


@pytest.fixture(scope="module")
def lagrange_model():
    """M(q) and f(q, q_dot, u, F) derived from the seed's energies and forces with sympy.

    Energies (1.5), (1.6), (1.10) with the bar mass m (the seed drops it there), (1.11);
    generalised forces (1.19), plus a horizontal push F on C by virtual work, F·d(x_C)/dq
    with x_C = x + l/2·sin(phi) (the seed's holonomic constraint); Euler-Lagrange (1.3).
    """
    t = sp.symbols("t")
    # The seed's own symbols, so the derivation reads like the document.
    M, I, R, m, l, theta, g, u = sp.symbols("M I R m l theta g u", positive=True)  # noqa: E741
    F = sp.symbols("F", real=True)
    x, phi = sp.Function("x")(t), sp.Function("phi")(t)
    x_dot, phi_dot = x.diff(t), phi.diff(t)
    kinetic_wheel = sp.Rational(1, 2) * (M + I / R**2) * x_dot**2
    kinetic_bar = (sp.Rational(1, 2) * m * (x_dot**2 + x_dot * phi_dot * l * sp.cos(phi) + phi_dot**2 * l**2 / 4)
                   + sp.Rational(1, 2) * theta * phi_dot**2)
    potential = m * g * l / 2 * sp.cos(phi)
    lagrangian = kinetic_wheel + kinetic_bar - potential
    x_c = x + l / 2 * sp.sin(phi)
    forces = [u / R + F * x_c.diff(x), -u + F * x_c.diff(phi)]
    equations = [
        sp.diff(lagrangian.diff(q.diff(t)), t) - lagrangian.diff(q) - force
        for q, force in zip([x, phi], forces, strict=True)
    ]
    xa, pa, xv, pv, xacc, pacc = sp.symbols("xa pa xv pv xacc pacc")
    substitutions = {x.diff(t, 2): xacc, phi.diff(t, 2): pacc}
    equations = [e.subs(substitutions).subs({x_dot: xv, phi_dot: pv}).subs({x: xa, phi: pa}) for e in equations]
    mass = sp.Matrix(equations).jacobian([xacc, pacc])
    forcing = -sp.Matrix(equations).subs({xacc: 0, pacc: 0})
    symbols = (pa, pv, u, F, M, R, I, m, l, theta, g)
    return sp.lambdify(symbols, sp.simplify(mass), "numpy"), sp.lambdify(symbols, sp.simplify(forcing), "numpy")


def test_mass_matrix_and_forcing_match_the_symbolic_derivation(lagrange_model):
    mass_fn, forcing_fn = lagrange_model
    for _ in range(50):
        p = random_params(RNG)
        phi, phi_dot, torque = RNG.uniform(-3, 3), RNG.uniform(-10, 10), RNG.uniform(-300, 300)
        force = RNG.uniform(-500, 500)
        args = (phi, phi_dot, torque, force, p.wheel_mass, p.wheel_radius, p.wheel_inertia,
                p.body_mass, p.body_length, p.body_inertia, p.gravity)
        expected_mass = np.array(mass_fn(*args), dtype=float)
        expected_forcing = np.array(forcing_fn(*args), dtype=float).reshape(2)
        m_xx, m_xphi, m_phiphi = physics.mass_matrix(phi, physics.model(p))
        np.testing.assert_allclose([[m_xx, m_xphi], [m_xphi, m_phiphi]], expected_mass, rtol=1e-12)
        segway = physics.model(p)
        f = physics.equations_of_motion(math.sin(phi), math.cos(phi), phi_dot, torque, force, segway)[3:]
        np.testing.assert_allclose(f, expected_forcing, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            physics.accelerations(phi, phi_dot, torque, segway, force=force),
            np.linalg.solve(expected_mass, expected_forcing), rtol=1e-9, atol=1e-9,
        )


def test_float_and_array_paths_agree():
    p = SegwayParams()
    states = RNG.uniform(-1, 1, size=(4, 100))
    torques = RNG.uniform(-200, 200, size=100)
    batched = physics.rk4_step(tuple(states), torques, 0.01, physics.model(p), np.sin, np.cos)
    for i in range(100):
        single = physics.rk4_step(tuple(float(v) for v in states[:, i]), float(torques[i]), 0.01, physics.model(p))
        np.testing.assert_allclose([b[i] for b in batched], single, rtol=0, atol=1e-12)


def rollout(state, dt, steps, p, torque=0.0, substeps=1):
    p = physics.model(p)
    trajectory = [state]
    for _ in range(steps):
        state = physics.integrate(state, torque, dt, substeps, p)
        trajectory.append(state)
    return trajectory


def test_energy_is_conserved_without_torque():
    # Hanging below the axle, the body swings without falling for the full 10 s.
    p = SegwayParams()
    start = (0.0, math.pi - 0.8, 0.3, 0.5)
    trajectory = rollout(start, 0.01, 1000, p)
    energies = np.array([physics.mechanical_energy(s, physics.model(p)) for s in trajectory])
    scale = np.abs(energies).max()
    assert np.abs(energies - energies[0]).max() / scale < 1e-6
    assert np.ptp([s[1] for s in trajectory]) > 1.0  # it really swung


def test_energy_is_conserved_until_the_fall():
    p = SegwayParams()
    trajectory = rollout((0.0, 0.05, 0.0, 0.0), 0.01, 1000, p)
    fall = next(i for i, s in enumerate(trajectory) if abs(s[1]) > 1.5)
    energies = np.array([physics.mechanical_energy(s, physics.model(p)) for s in trajectory[:fall]])
    assert np.abs(energies - energies[0]).max() / abs(energies[0]) < 1e-6


def test_power_balance_with_torque():
    """dE/dt along the exact vector field equals u·(x_dot/R - phi_dot) at random states."""
    for _ in range(50):
        p = random_params(RNG)
        state = np.array([RNG.uniform(-1, 1), RNG.uniform(-1.5, 1.5), RNG.uniform(-3, 3), RNG.uniform(-3, 3)])
        torque = RNG.uniform(-p.max_torque, p.max_torque)
        derivative = np.array(physics.state_derivative(tuple(state), torque, physics.model(p)))
        h = 1e-6
        energy_rate = (physics.mechanical_energy(tuple(state + h * derivative), physics.model(p))
                       - physics.mechanical_energy(tuple(state - h * derivative), physics.model(p))) / (2 * h)
        power = physics.motor_power(tuple(state), torque, physics.model(p))
        assert energy_rate == pytest.approx(power, rel=1e-5, abs=1e-5 * (1 + abs(power)))


def test_power_balance_with_a_push():
    """A push F on C adds its power F·v_C,x, v_C,x = x_dot + l/2·cos(phi)·phi_dot (eq. 1.8), to the motor's."""
    for _ in range(50):
        p = random_params(RNG)
        segway = physics.model(p)
        state = np.array([RNG.uniform(-1, 1), RNG.uniform(-1.5, 1.5), RNG.uniform(-3, 3), RNG.uniform(-3, 3)])
        torque, force = RNG.uniform(-p.max_torque, p.max_torque), RNG.uniform(-300, 300)
        derivative = np.array(physics.state_derivative(tuple(state), torque, segway, force=force))
        h = 1e-6
        energy_rate = (physics.mechanical_energy(tuple(state + h * derivative), segway)
                       - physics.mechanical_energy(tuple(state - h * derivative), segway)) / (2 * h)
        push_power = force * (state[2] + 0.5 * p.body_length * math.cos(state[1]) * state[3])
        power = physics.motor_power(tuple(state), torque, segway) + push_power
        assert energy_rate == pytest.approx(power, rel=1e-5, abs=1e-5 * (1 + abs(power)))


def lagged_reference(start, command, time_constant, duration, p):
    """The 5-state ODE of mechanics and motor (u' = (command - u)/tau), integrated by DOP853 at 1e-13."""
    segway = physics.model(p)

    def rhs(_, y):
        return (*physics.state_derivative(tuple(y[:4]), y[4], segway), (command - y[4]) / time_constant)

    return scipy.integrate.solve_ivp(rhs, (0, duration), [*start, 0.0], method="DOP853",
                                     rtol=1e-13, atol=1e-13).y[:, -1]


def test_lagged_torque_matches_the_five_state_ode_at_fourth_order():
    p = SegwayParams()
    segway = physics.model(p)
    start, command, tau, duration = (0.0, 0.1, 0.2, -0.3), 60.0, 0.05, 0.4
    reference = lagged_reference(start, command, tau, duration, p)
    errors = []
    for steps in (20, 40, 80, 160):
        state, torque = start, 0.0
        for _ in range(steps):
            *state, torque = physics.integrate_lagged(state, torque, command, tau, duration / steps, 1, segway)
        # The torque is the lag's exact solution, to round-off.
        assert torque == pytest.approx(command * (1 - math.exp(-duration / tau)), rel=1e-12)
        errors.append(np.abs(np.array(state) - reference[:4]).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-8 and np.all((orders > 3.8) & (orders < 4.2)), (errors, orders)


def test_substeps_of_a_lagged_step_are_lagged_steps():
    segway = physics.model(SegwayParams())
    state, torque = (0.1, 0.2, -0.3, 0.4), 10.0
    two = physics.integrate_lagged(state, torque, 50.0, 0.03, 0.02, 2, segway)
    half = physics.integrate_lagged(state, torque, 50.0, 0.03, 0.01, 1, segway)
    manual = physics.integrate_lagged(half[:4], half[4], 50.0, 0.03, 0.01, 1, segway)
    assert two == manual


def test_energy_change_over_a_trajectory_equals_the_work_done():
    p = SegwayParams()
    torque, dt, steps = 40.0, 0.001, 500
    trajectory = rollout((0.0, 0.1, 0.0, 0.0), dt, steps, p, torque)
    power = np.array([physics.motor_power(s, torque, physics.model(p)) for s in trajectory])
    work = scipy.integrate.simpson(power, dx=dt)
    segway = physics.model(p)
    change = physics.mechanical_energy(trajectory[-1], segway) - physics.mechanical_energy(trajectory[0], segway)
    assert change == pytest.approx(work, rel=1e-6)


def test_rk4_converges_at_fourth_order():
    p = SegwayParams()
    start, torque, duration = (0.0, 0.3, 0.5, -0.4), 25.0, 1.0

    def rhs(_, y):
        return physics.state_derivative(tuple(y), torque, physics.model(p))

    reference = scipy.integrate.solve_ivp(rhs, (0, duration), start, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for steps in (25, 50, 100, 200):
        end = rollout(start, duration / steps, steps, p, torque)[-1]
        errors.append(np.linalg.norm(np.array(end) - reference))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


def test_substeps_split_the_step():
    p = SegwayParams()
    state = (0.1, 0.2, -0.3, 0.4)
    segway = physics.model(p)
    two = physics.integrate(state, 10.0, 0.02, 2, segway)
    manual = physics.rk4_step(physics.rk4_step(state, 10.0, 0.01, segway), 10.0, 0.01, segway)
    assert two == manual


@pytest.mark.parametrize("seed", range(5))
def test_linearisation_has_one_unstable_eigenvalue_equal_to_the_analytic_value(seed):
    p = SegwayParams() if seed == 0 else random_params(np.random.default_rng(seed))
    a, b = physics.linearization(p)
    eigenvalues = np.linalg.eigvals(a)
    unstable = eigenvalues[eigenvalues.real > 1e-9]
    assert len(unstable) == 1 and abs(unstable[0].imag) < 1e-12
    # Independently: det(s²·M0 - diag(0, m g l/2)) = 0 for the nonzero roots.
    m_xx = p.body_mass + p.wheel_mass + p.wheel_inertia / p.wheel_radius**2
    m_phiphi = p.body_mass * p.body_length**2 / 4 + p.body_inertia
    coupling = p.body_mass * p.body_length / 2
    expected = math.sqrt(p.body_mass * p.gravity * p.body_length / 2 * m_xx / (m_xx * m_phiphi - coupling**2))
    assert unstable[0].real == pytest.approx(expected, rel=1e-10)
    assert physics.unstable_eigenvalue(p) == pytest.approx(expected, rel=1e-12)


def test_linearisation_matches_finite_differences_of_the_dynamics():
    p = SegwayParams()
    a, b = physics.linearization(p)
    h = 1e-6
    numeric_a = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        numeric_a[:, j] = (np.array(physics.state_derivative(tuple(e), 0.0, physics.model(p)))
                           - np.array(physics.state_derivative(tuple(-e), 0.0, physics.model(p)))) / (2 * h)
    numeric_b = (np.array(physics.state_derivative((0.0,) * 4, h, physics.model(p)))
                 - np.array(physics.state_derivative((0.0,) * 4, -h, physics.model(p)))) / (2 * h)
    np.testing.assert_allclose(a, numeric_a, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(b[:, 0], numeric_b, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("field", list(SegwayParams.__dataclass_fields__))
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "1.0", None, True])
def test_bad_params_raise_naming_the_field(field, bad):
    with pytest.raises(ValueError, match=field):
        SegwayParams(**{field: bad})


def test_params_are_frozen_and_replace_validates():
    p = SegwayParams()
    with pytest.raises(AttributeError):
        p.body_mass = 1.0
    assert p.replace(body_mass=50).body_mass == 50.0
    with pytest.raises(ValueError, match="wheel_radius"):
        p.replace(wheel_radius=-1)
    with pytest.raises(ValueError, match="unknown"):
        p.replace(mass=1)


def ulps_off(value, reference):
    """|value - reference| in units of the reference's last place (ULP), element-wise."""
    return np.abs(value - reference) / np.spacing(np.abs(reference))


@pytest.mark.parametrize("name", ["sin", "cos"])
def test_the_branch_free_trig_is_within_two_ulp_of_the_c_library(name):
    """segway_gym.sim.trig, which the numba kernels hand the physics: checked against numpy's (the C
    library's) on every quadrant up to the documented range, and next to its zeros at k·π/2."""
    from segway_gym.sim import trig

    ours, reference = getattr(trig, name), getattr(np, name)
    for bound in (1.0, 10.0, 1e3, 1.6e6):
        x = RNG.uniform(-bound, bound, 200_000)
        assert ulps_off(ours(x), reference(x)).max() <= 2.0, bound
    multiples = np.arange(-1_000_000, 1_000_000, 7.0) * (np.pi / 2)
    assert np.abs(ours(multiples) - reference(multiples)).max() < 1e-24
    for nudge in (1e-9, 1e-5):
        assert ulps_off(ours(multiples + nudge), reference(multiples + nudge)).max() <= 2.0
    # The same function serves floats (here against math) and gives NaN where math refuses.
    for x in (0.0, 0.3, -2.0, math.pi, 1e5):
        assert ulps_off(ours(x), getattr(math, name)(x)) <= 2.0 or abs(ours(x) - getattr(math, name)(x)) < 1e-24
    assert all(math.isnan(ours(x)) for x in (math.nan, math.inf, -math.inf))


def test_an_rk4_step_with_the_branch_free_trig_matches_the_c_librarys():
    from segway_gym.sim import trig

    segway = physics.model(SegwayParams())
    states = tuple(RNG.uniform(-1, 1, (4, 1000)) * np.array([[1.0], [0.5], [2.0], [3.0]]))
    torque = RNG.uniform(-200, 200, 1000)
    ours = physics.integrate(states, torque, 0.01, 2, segway, trig.sin, trig.cos)
    reference = physics.integrate(states, torque, 0.01, 2, segway, np.sin, np.cos)
    np.testing.assert_allclose(ours, reference, rtol=1e-14, atol=1e-15)
