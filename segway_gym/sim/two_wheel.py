"""The two-wheeled Segway on a level floor: two motors, a heading, a path on the floor.

The model extends the planar one (:mod:`segway_gym.sim.physics`) to the machine
that turns by the difference of its wheel torques. Its state is

    (x, y, heading, pitch, speed, yaw_rate, pitch_rate)

in m, m, rad, rad, m/s, rad/s, rad/s: the axle's midpoint P on the floor, the
heading ψ from the floor's x axis (counter-clockwise), the body's pitch φ from
the upright (positive leaning forward, as the planar model's tilt), and the
generalised speeds v (P's forward speed), ψ̇ and φ̇. Both wheels roll without
slipping, forwards and sideways; these constraints are nonholonomic, so the
equations are derived by Kane's method, not by Lagrange on the reduced energy
(which would drop the two terms that couple the speed and the yaw through the
body's height: ``docs/physics.md``, "The two-wheeled Segway").

With the generalised speeds w = (v, ψ̇, φ̇), M(φ)·ẇ = f(φ, w, τ_L, τ_R, F):

    M = [[ m_vv,          0,      m_b·h·cos φ ],
         [ 0,             m_ψψ(φ), 0          ],
         [ m_b·h·cos φ,   0,      m_φφ        ]]

    m_vv = m_b + 2·m_w + 2·J_a/R²,  m_φφ = m_b·h² + I_pitch,
    m_ψψ = m_w·d²/2 + 2·J_d + J_a·d²/(2R²) + I_yaw + (m_b·h² + I_roll − I_yaw)·sin²φ

    f_v = (τ_L + τ_R)/R + m_b·h·(φ̇² + ψ̇²)·sin φ + F_forward
    f_ψ = d/(2R)·(τ_R − τ_L) − 2·(m_b·h² + I_roll − I_yaw)·sin φ·cos φ·ψ̇·φ̇ − m_b·h·sin φ·ψ̇·v + F_lateral·h·sin φ
    f_φ = −(τ_L + τ_R) + m_b·g·h·sin φ + (m_b·h² + I_roll − I_yaw)·sin φ·cos φ·ψ̇² + F_forward·h·cos φ

and the floor kinematics ẋ = v·cos ψ, ẏ = v·sin ψ. With equal torques and no
yaw rate the (v, φ) rows are the planar model's eq. 1.28 for a wheel that is
both wheels together (:meth:`TwoWheelParams.planar`); the code computes them
with the planar functions, and adds only what turning brings.

Tyres of different radii (``wheel_radius_difference`` δ = R_L − R_R) tilt the
axle by the camber α = atan(δ/d); that geometry is modelled exactly and couples
all three speeds (m_vψ, m_ψφ ≠ 0, each wheel with its own radius, gravity's
lever h·cos α): ``docs/physics.md``, "A left/right tyre mismatch". With δ = 0
every added term is exactly zero and the equations above hold bit for bit.

Like the planar physics, every function takes the math functions (``sin``,
``cos``) it uses, so the same formula serves Python floats and numpy arrays.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

from segway_gym.sim import physics
from segway_gym.sim.disturbances import MachineRandomization
from segway_gym.sim.params import MachineParams, ParamsTuple, SegwayParams

STATE_NAMES = ("x", "y", "heading", "pitch", "speed", "yaw_rate", "pitch_rate")
"""The state's components, in order (m, m, rad, rad, m/s, rad/s, rad/s)."""


@dataclass(frozen=True, slots=True)
class TwoWheelParams(MachineParams):
    """Physical parameters of the two-wheeled Segway (``docs/physics.md``, "The two-wheeled Segway").

    The defaults are the planar model's default machine (:class:`SegwayParams`) split over two wheels and
    two motors, with what the plane did not need: a track width of 0.53 m between the tyres' centres (a
    Segway PT i2 is about 0.63 m wide over its tyres), each tyre's inertia about a diameter (a ring's half
    of its axial inertia plus its width: 0.1 kg·m²), and the body's roll and yaw inertias about its centre
    of gravity (roll as pitch for a body as wide as deep; yaw that of a 0.4 m wide rider and chassis
    standing upright, about 2.5 kg·m²). So :meth:`planar` of the default is ``SegwayParams()``.

    >>> TwoWheelParams().planar() == SegwayParams()
    True
    >>> TwoWheelParams(track_width=0)
    Traceback (most recent call last):
    ...
    ValueError: TwoWheelParams.track_width must be a finite number in [1e-06, 1e+06], got 0.0
    """

    wheel_mass: float = 5.0
    """m_w, kg: the mass of each wheel."""
    wheel_radius: float = 0.24
    """R, m: the wheels' radius."""
    wheel_inertia: float = 0.175
    """J_a, kg·m²: each wheel's inertia about its axle."""
    wheel_diameter_inertia: float = 0.1
    """J_d, kg·m²: each wheel's inertia about a diameter (what yawing spins it about)."""
    track_width: float = 0.53
    """d, m: the distance between the wheels' centres along the axle."""
    body_mass: float = 110.0
    """m_b, kg: the body's mass (chassis and rider); the planar model's m."""
    body_height: float = 0.8
    """h, m: the height of the body's centre of gravity C above the axle; the planar model's l/2."""
    body_pitch_inertia: float = 23.5
    """I_pitch, kg·m²: the body's inertia about the axle's direction through C; the planar model's θ."""
    body_roll_inertia: float = 23.5
    """I_roll, kg·m²: the body's inertia about its forward axis through C."""
    body_yaw_inertia: float = 2.5
    """I_yaw, kg·m²: the body's inertia about its own up axis through C."""
    gravity: float = 9.81
    """g, m/s²."""
    max_torque: float = 100.0
    """N·m: each motor's limit; an action of ±1 applies it (two of them make the planar model's 200)."""
    wheel_radius_difference: float = 0.0
    """δ, m: the left tyre's rolling radius less the right's, R_L = R + δ/2 and R_R = R − δ/2 (a tyre's
    pressure or wear); the axle then rolls tilted by the camber atan(δ/d), and equal torques turn the machine.
    In [−0.05, 0.05] m and less than R in size; 0 (default) is the symmetric machine."""

    FIELD_LIMITS: ClassVar[dict[str, tuple[float, float]]] = {"wheel_radius_difference": (-0.05, 0.05)}

    def __post_init__(self) -> None:
        MachineParams.__post_init__(self)  # not super(): a slots dataclass's class is rebuilt
        if abs(self.wheel_radius_difference) >= self.wheel_radius:
            raise ValueError(f"TwoWheelParams.wheel_radius_difference must be less than wheel_radius "
                             f"({self.wheel_radius}) in size, got {self.wheel_radius_difference}")

    def planar(self) -> SegwayParams:
        """The planar machine that this one is when it does not turn: one wheel of both wheels' mass and axle
        inertia, a body of length 2h with the pitch inertia, one motor of both motors' limit. A machine whose
        tyres differ has no planar twin (equal torques turn it); this is the one with the mean radius."""
        return SegwayParams(*planar_fields(self))


def planar_fields(params) -> ParamsTuple:
    """The fields of :meth:`TwoWheelParams.planar` from anything with TwoWheelParams' field names: floats, or
    arrays of machines (one per env of a batch), unvalidated."""
    p = params
    return ParamsTuple(wheel_mass=2.0 * p.wheel_mass, wheel_radius=p.wheel_radius, wheel_inertia=2.0 * p.wheel_inertia,
                       body_mass=p.body_mass, body_length=2.0 * p.body_height, body_inertia=p.body_pitch_inertia,
                       gravity=p.gravity, max_torque=2.0 * p.max_torque)


TWO_WHEEL_FIELDS = tuple(field.name for field in dataclasses.fields(TwoWheelParams))
"""The field names of :class:`TwoWheelParams`, in order."""

TwoWheelParamsTuple = NamedTuple("TwoWheelParamsTuple", [(name, float) for name in TWO_WHEEL_FIELDS])
TwoWheelParamsTuple.__doc__ = """The fields of :class:`TwoWheelParams` as a plain named tuple; with arrays as its items,
one machine per env of a batch (what :func:`model` takes for machines drawn from ranges)."""


class TwoWheelModel(NamedTuple):
    """The coefficients of M and f that depend on the machine alone, computed once per machine. With equal tyres
    (δ = 0) every ``*_excess``, ``camber_sine`` and ``speed_yaw_inertia`` is exactly 0, and the equations are
    bit for bit those of the symmetric machine."""

    sagittal: physics.Model  # the (v, φ) rows: the planar model of the mean machine, m_vv and gravity for δ
    yaw_upright: float  # m_ψψ at φ = 0: s²·m_φφ + c²·(m_w·d²/2 + 2·J_d + J_a·d²/4·(1/R_L² + 1/R_R²) + I_yaw)
    yaw_tilt: float  # c²·(m_b·h² + I_roll − I_yaw): how m_ψψ grows with sin²φ
    half_track_over_radius: float  # d/(2R): yaw torque per unit of torque difference on equal tyres
    camber_sine: float  # s = sin α, α = atan(δ/d) the axle's tilt (the left side up for δ > 0)
    speed_yaw_inertia: float  # J_a·c·d/2·(1/R_R² − 1/R_L²): m_vψ at φ = ±π/2
    left_inverse_radius_excess: float  # 1/R_L − 1/R
    right_inverse_radius_excess: float  # 1/R_R − 1/R
    left_yaw_lever_excess: float  # c·d/(2R_L) + s − d/(2R): θ̇_L = v/R_L − (d/(2R) + this)·ψ̇
    right_yaw_lever_excess: float  # c·d/(2R_R) − s − d/(2R): θ̇_R = v/R_R + (d/(2R) + this)·ψ̇


def model(params) -> TwoWheelModel:
    """The :class:`TwoWheelModel` of ``params``: a TwoWheelParams, or a :data:`TwoWheelParamsTuple` of arrays
    (one machine per env). Arithmetic only (the camber's cosine as 1/√(1 + tan²)), so arrays work as floats."""
    p = params
    half_track = 0.5 * p.track_width
    radius = p.wheel_radius
    left_radius = radius + 0.5 * p.wheel_radius_difference
    right_radius = radius - 0.5 * p.wheel_radius_difference
    tangent = p.wheel_radius_difference / p.track_width
    cosine = (1.0 + tangent * tangent) ** -0.5  # exactly 1 for δ = 0
    sine = tangent * cosine
    nominal_square = 1.0 / (radius * radius)
    left_square, right_square = 1.0 / (left_radius * left_radius), 1.0 / (right_radius * right_radius)
    # Written as the symmetric machine's terms plus what the difference adds, which is exactly 0 for δ = 0.
    inertia_excess = p.wheel_inertia * (left_square + right_square - 2.0 * nominal_square)
    planar = physics.model(planar_fields(p))
    sagittal = physics.Model(planar.m_xx + inertia_excess, planar.m_phiphi, planar.coupling,
                             planar.gravity_moment * cosine, planar.inverse_radius, planar.half_length)
    spin_yaw = (2.0 * p.wheel_mass * half_track * half_track + 2.0 * p.wheel_diameter_inertia
                + 2.0 * p.wheel_inertia * half_track * half_track / (radius * radius) + p.body_yaw_inertia
                + half_track * half_track * inertia_excess)
    yaw_upright = sine * sine * planar.m_phiphi + cosine * cosine * spin_yaw
    yaw_tilt = cosine * cosine * (p.body_mass * p.body_height * p.body_height + p.body_roll_inertia
                                  - p.body_yaw_inertia)
    half_track_over_radius = half_track / radius
    inverse_radius = planar.inverse_radius
    return TwoWheelModel(
        sagittal, yaw_upright, yaw_tilt, half_track_over_radius, sine,
        p.wheel_inertia * cosine * half_track * (right_square - left_square),
        1.0 / left_radius - inverse_radius, 1.0 / right_radius - inverse_radius,
        cosine * half_track / left_radius + sine - half_track_over_radius,
        cosine * half_track / right_radius - sine - half_track_over_radius)


def equations_of_motion(sin_pitch, cos_pitch, speed, yaw_rate, pitch_rate, left_torque, right_torque,
                        forward_force, lateral_force, machine: TwoWheelModel):
    """M and f of the module docstring: ``(m_vv, m_vφ, m_φφ, m_ψψ, m_vψ, m_ψφ, f_v, f_ψ, f_φ)``.

    The (v, φ) part is the planar :func:`~segway_gym.sim.physics.equations_of_motion` with the summed torque
    and the forward push; turning adds the centrifugal terms ψ̇²·(...) and the yaw row, and a tyre mismatch
    the camber's couplings and each wheel's own radius.
    """
    sagittal = machine.sagittal
    m_vv, m_vphi, m_phiphi, f_v, f_phi = physics.equations_of_motion(
        sin_pitch, cos_pitch, pitch_rate, left_torque + right_torque, forward_force, sagittal)
    camber = machine.camber_sine
    tilt_product = machine.yaw_tilt * sin_pitch * cos_pitch
    lean = sagittal.coupling * sin_pitch
    f_v = (f_v + lean * yaw_rate * (yaw_rate + 2.0 * camber * pitch_rate)
           + (machine.left_inverse_radius_excess * left_torque + machine.right_inverse_radius_excess * right_torque))
    f_phi = (f_phi + tilt_product * yaw_rate * yaw_rate
             + camber * sin_pitch * (lateral_force * sagittal.half_length - sagittal.coupling * yaw_rate * speed))
    m_psipsi = machine.yaw_upright + machine.yaw_tilt * sin_pitch * sin_pitch
    f_psi = (machine.half_track_over_radius * (right_torque - left_torque)
             - 2.0 * tilt_product * yaw_rate * pitch_rate
             - lean * yaw_rate * speed
             + lateral_force * sagittal.half_length * sin_pitch
             + (machine.right_yaw_lever_excess * right_torque - machine.left_yaw_lever_excess * left_torque
                + camber * sagittal.half_length * cos_pitch * forward_force))
    return (m_vv, m_vphi, m_phiphi, m_psipsi, machine.speed_yaw_inertia + camber * m_vphi, camber * m_phiphi,
            f_v, f_psi, f_phi)


def accelerations(pitch, speed, yaw_rate, pitch_rate, left_torque, right_torque, machine: TwoWheelModel,
                  sin=math.sin, cos=math.cos, forward_force=0.0, lateral_force=0.0):
    """``(v̇, ψ̈, φ̈) = M⁻¹·f``, by the (v, φ) block's 2×2 solve (the planar model's) and the yaw row's Schur
    complement; on equal tyres the block does not couple to the yaw (``m_vψ = m_ψφ = 0``) and this is the
    planar solve and ψ̈ = f_ψ/m_ψψ exactly."""
    m_vv, m_vphi, m_phiphi, m_psipsi, m_vpsi, m_psiphi, f_v, f_psi, f_phi = equations_of_motion(
        sin(pitch), cos(pitch), speed, yaw_rate, pitch_rate, left_torque, right_torque, forward_force,
        lateral_force, machine)
    free_speed, free_pitch = physics.solve_mass_matrix(m_vv, m_vphi, m_phiphi, f_v, f_phi)
    speed_per_yaw, pitch_per_yaw = physics.solve_mass_matrix(m_vv, m_vphi, m_phiphi, m_vpsi, m_psiphi)
    yaw_acceleration = ((f_psi - m_vpsi * free_speed - m_psiphi * free_pitch)
                        / (m_psipsi - m_vpsi * speed_per_yaw - m_psiphi * pitch_per_yaw))
    return (free_speed - speed_per_yaw * yaw_acceleration, yaw_acceleration,
            free_pitch - pitch_per_yaw * yaw_acceleration)


def state_derivative(state, left_torque, right_torque, machine: TwoWheelModel, sin=math.sin, cos=math.cos,
                     push_x=0.0, push_y=0.0):
    """d/dt of the 7-state under the wheel torques (N·m) and a horizontal push (N, in the floor's axes) on C."""
    _, _, heading, pitch, speed, yaw_rate, pitch_rate = state
    cos_heading, sin_heading = cos(heading), sin(heading)
    forward_force = push_x * cos_heading + push_y * sin_heading
    lateral_force = push_y * cos_heading - push_x * sin_heading
    speed_dot, yaw_acceleration, pitch_acceleration = accelerations(
        pitch, speed, yaw_rate, pitch_rate, left_torque, right_torque, machine, sin, cos, forward_force,
        lateral_force)
    return (speed * cos_heading, speed * sin_heading, yaw_rate, pitch_rate,
            speed_dot, yaw_acceleration, pitch_acceleration)


def rk4_step(state, left_torque, right_torque, dt, machine: TwoWheelModel, sin=math.sin, cos=math.cos,
             push_x=0.0, push_y=0.0):
    """One classic fourth-order Runge–Kutta step of ``dt`` with the torques and push held."""
    return rk4_stages(state, left_torque, left_torque, left_torque, right_torque, right_torque, right_torque, dt,
                      machine, sin, cos, push_x, push_y)


def rk4_stages(state, left_start, left_mid, left_end, right_start, right_mid, right_end, dt, machine: TwoWheelModel,
               sin=math.sin, cos=math.cos, push_x=0.0, push_y=0.0):
    """The four stages of :func:`rk4_step`, with each wheel's torque at the start, the middle and the end of the
    step (held, or a lagging motor's, :func:`~segway_gym.sim.physics.lag_profile`); the push is held.

    The stages are written out over the seven components (a generator over them cost a third of the single
    env's step); the planar model's :func:`~segway_gym.sim.physics.rk4_stages` is the same scheme for its four.
    """
    x, y, heading, pitch, speed, yaw_rate, pitch_rate = state
    half = 0.5 * dt
    a = state_derivative(state, left_start, right_start, machine, sin, cos, push_x, push_y)
    b = state_derivative((x + half * a[0], y + half * a[1], heading + half * a[2], pitch + half * a[3],
                          speed + half * a[4], yaw_rate + half * a[5], pitch_rate + half * a[6]),
                         left_mid, right_mid, machine, sin, cos, push_x, push_y)
    c = state_derivative((x + half * b[0], y + half * b[1], heading + half * b[2], pitch + half * b[3],
                          speed + half * b[4], yaw_rate + half * b[5], pitch_rate + half * b[6]),
                         left_mid, right_mid, machine, sin, cos, push_x, push_y)
    d = state_derivative((x + dt * c[0], y + dt * c[1], heading + dt * c[2], pitch + dt * c[3],
                          speed + dt * c[4], yaw_rate + dt * c[5], pitch_rate + dt * c[6]),
                         left_end, right_end, machine, sin, cos, push_x, push_y)
    sixth = dt / 6.0
    return (x + sixth * (a[0] + 2.0 * (b[0] + c[0]) + d[0]), y + sixth * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
            heading + sixth * (a[2] + 2.0 * (b[2] + c[2]) + d[2]), pitch + sixth * (a[3] + 2.0 * (b[3] + c[3]) + d[3]),
            speed + sixth * (a[4] + 2.0 * (b[4] + c[4]) + d[4]),
            yaw_rate + sixth * (a[5] + 2.0 * (b[5] + c[5]) + d[5]),
            pitch_rate + sixth * (a[6] + 2.0 * (b[6] + c[6]) + d[6]))


def integrate(state, left_torque, right_torque, dt, substeps, machine: TwoWheelModel, sin=math.sin, cos=math.cos,
              push_x=0.0, push_y=0.0):
    """``substeps`` RK4 steps of dt/substeps each, torques and push held."""
    if substeps == 1:  # no inner loop: the compiled batch's physics loop can then be vectorised
        return rk4_step(state, left_torque, right_torque, dt, machine, sin, cos, push_x, push_y)
    h = dt / substeps
    for _ in range(substeps):
        state = rk4_step(state, left_torque, right_torque, h, machine, sin, cos, push_x, push_y)
    return state


def integrate_lagged(state, left_torque, right_torque, left_command, right_command, time_constant, dt, substeps,
                     machine: TwoWheelModel, sin=math.sin, cos=math.cos, push_x=0.0, push_y=0.0):
    """Advance ``dt`` with motors that lag their held commands: ``(state after dt, left torque, right torque)``.

    Each applied torque (N·m) relaxes towards its command with ``time_constant`` (s, > 0) exactly, as the planar
    model's motor does (:func:`~segway_gym.sim.physics.integrate_lagged`), and each RK4 stage sees its value at
    that stage's time.
    """
    h = dt / substeps
    for _ in range(substeps):
        # Unpacked by name, not with *: numba's inliner (the compiled batch) refuses star-arguments.
        left_start, left_mid, left_end = physics.lag_profile(left_torque, left_command, time_constant, h)
        right_start, right_mid, right_end = physics.lag_profile(right_torque, right_command, time_constant, h)
        state = rk4_stages(state, left_start, left_mid, left_end, right_start, right_mid, right_end, h, machine, sin,
                           cos, push_x, push_y)
        left_torque, right_torque = left_end, right_end
    return state, left_torque, right_torque


def wheel_rates(state, machine: TwoWheelModel):
    """(θ̇_L, θ̇_R): each wheel's spin about the axle relative to the axle's frame (rad/s, positive rolling
    forward), from the rolling constraints R_L·(θ̇_L + s·ψ̇) = v − c·(d/2)·ψ̇ and R_R·(θ̇_R + s·ψ̇) = v + c·(d/2)·ψ̇
    (on equal tyres R·θ̇ = v ∓ (d/2)·ψ̇)."""
    speed, yaw_rate = state[4], state[5]
    inverse_radius = machine.sagittal.inverse_radius
    lever = machine.half_track_over_radius
    return (speed * (inverse_radius + machine.left_inverse_radius_excess)
            - (lever + machine.left_yaw_lever_excess) * yaw_rate,
            speed * (inverse_radius + machine.right_inverse_radius_excess)
            + (lever + machine.right_yaw_lever_excess) * yaw_rate)


def kinetic_energy(state, machine: TwoWheelModel, cos=math.cos):
    """T = ½·wᵀ·M(φ)·w for w = (v, ψ̇, φ̇) (J): the planar part, ½·m_ψψ(φ)·ψ̇², and a tyre mismatch's
    m_vψ·v·ψ̇ + m_ψφ·ψ̇·φ̇."""
    _, _, _, pitch, speed, yaw_rate, pitch_rate = state
    sagittal = machine.sagittal
    cos_pitch = cos(pitch)
    sin_squared = 1.0 - cos_pitch ** 2
    yaw_inertia = machine.yaw_upright + machine.yaw_tilt * sin_squared
    camber = machine.camber_sine
    return (physics.kinetic_energy((0.0, pitch, speed, pitch_rate), sagittal, cos)
            + 0.5 * yaw_inertia * yaw_rate * yaw_rate
            + yaw_rate * ((machine.speed_yaw_inertia + camber * sagittal.coupling * cos_pitch) * speed
                          + camber * sagittal.m_phiphi * pitch_rate))


def potential_energy(state, machine: TwoWheelModel, cos=math.cos):
    """U = m_b·g·h·c·cos φ (J), zero at the axle's height: the planar model's, with the camber's cosine c."""
    return physics.potential_energy((0.0, state[3], 0.0, 0.0), machine.sagittal, cos)


def mechanical_energy(state, machine: TwoWheelModel, cos=math.cos):
    return kinetic_energy(state, machine, cos) + potential_energy(state, machine, cos)


def motor_power(state, left_torque, right_torque, machine: TwoWheelModel):
    """The motors' power into the machine, τ_L·(θ̇_L − φ̇) + τ_R·(θ̇_R − φ̇) (W): each acts between its wheel
    and the body."""
    left_rate, right_rate = wheel_rates(state, machine)
    pitch_rate = state[6]
    return left_torque * (left_rate - pitch_rate) + right_torque * (right_rate - pitch_rate)


@dataclass(frozen=True)
class TwoWheelRandomization(MachineRandomization):
    """:class:`~segway_gym.sim.disturbances.MachineRandomization` of the two-wheeled machine: each named
    :class:`TwoWheelParams` field uniform in its range."""

    fields: ClassVar[tuple[str, ...]] = TWO_WHEEL_FIELDS
    machine_class: ClassVar[str] = "TwoWheelParams"
    params_class: ClassVar[type] = TwoWheelParams
