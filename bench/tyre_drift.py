"""How a left/right tyre mismatch makes the two-wheeled machine drift (docs/physics.md, "A left/right tyre
mismatch").

    python bench/tyre_drift.py

The default machine, balanced by a pitch-and-speed feedback that gives both wheels the same torque, accelerates
from rest to 1 m/s; after 3 s the table shows the yaw rate and heading that the mismatch alone has given it,
for a few differences δ = R_L − R_R (a symmetric machine stays at ψ = 0 exactly). Then the energy drift of
RK4 over 10 s without torque, swinging below the axle, at two step sizes (the field conserves energy).
"""

from __future__ import annotations

import math

from segway_gym.sim import two_wheel
from segway_gym.sim.two_wheel import TwoWheelParams


def drive(difference: float, seconds: float = 3.0, dt: float = 0.01) -> tuple:
    machine = two_wheel.model(TwoWheelParams(wheel_radius_difference=difference))
    state = (0.0,) * 7
    for _ in range(round(seconds / dt)):
        torque = 300.0 * state[3] + 60.0 * state[6] + 40.0 * (state[4] - 1.0)  # the same for both wheels
        state = two_wheel.integrate(state, torque, torque, dt, 1, machine)
    return state


def main() -> None:
    print(f"{'δ (mm)':>8} {'speed (m/s)':>12} {'yaw rate (rad/s)':>17} {'heading (rad)':>14}")
    for difference in (0.0, 0.002, 0.004, 0.01, -0.004):
        state = drive(difference)
        print(f"{1000 * difference:>8.1f} {state[4]:>12.3f} {state[5]:>17.4f} {state[2]:>14.3f}")
    machine = two_wheel.model(TwoWheelParams(wheel_radius_difference=0.02))
    for dt in (0.01, 0.005):
        state = (0.0, 0.0, 0.3, math.pi - 0.8, 0.5, 1.5, 0.4)
        start = two_wheel.mechanical_energy(state, machine)
        worst = 0.0
        for _ in range(round(10.0 / dt)):
            state = two_wheel.integrate(state, 0.0, 0.0, dt, 1, machine)
            worst = max(worst, abs(two_wheel.mechanical_energy(state, machine) - start))
        print(f"δ = 20 mm, no torque, dt = {dt} s: energy drift {worst / abs(start):.1e} of the energy over 10 s")


if __name__ == "__main__":
    main()
