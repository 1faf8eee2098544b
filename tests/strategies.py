"""hypothesis strategies shared by the property tests."""

from hypothesis import strategies as st

from segway_gym import SegwayParams


def positive(low: float, high: float):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


params = st.builds(
    SegwayParams,
    wheel_mass=positive(0.2, 50.0),
    wheel_radius=positive(0.03, 0.5),
    wheel_inertia=positive(1e-4, 2.0),
    body_mass=positive(0.5, 200.0),
    body_length=positive(0.1, 2.5),
    body_inertia=positive(1e-3, 50.0),
    gravity=positive(1.0, 20.0),
    max_torque=positive(0.1, 500.0),
)
