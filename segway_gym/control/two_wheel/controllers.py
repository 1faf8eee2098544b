"""Classical controllers of the two-wheeled Segway: LQR on its linearisation, and pure pursuit along a path.

Linearised about the upright at rest, the two-wheeled model splits in two: the
planar model in (φ, v, φ̇) driven by the sum of the torques, and the yaw rate
driven by their difference, ``m_ψψ(0)·ψ̈ = d/(2R)·(τ_R − τ_L)`` (``docs/physics.md``,
"The two-wheeled Segway"). Upright motion at any constant speed and yaw rate is
an equilibrium with no torque, so one gain regulates the errors to the commands:

    a = −K·(φ, v − v_cmd, ψ̇ − ψ̇_cmd, φ̇)

with K the discrete LQR gain at the env's dt for the reward's own weights
(tilt, speed, yaw rate, tilt rate; torque on each wheel at half the weight,
as the reward's mean of squares has it). On a path, pure pursuit turns the
path ahead into the commands: v_cmd is the path speed and ψ̇_cmd = v_cmd·κ, the
curvature κ = 2·l/(f² + l²) of the arc from the axle through the lookahead point
(f ahead, l to the left) nearest ``pursuit_distance`` metres along the path.

Controllers are callables from observation(s) to action(s), like the planar
ones: a (C,) observation gives a (2,) action, an (N, C) batch gives (N, 2).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from segway_gym.control.common import discretize
from segway_gym.envs.two_wheel.task import TwoWheelTask
from segway_gym.sim import physics, two_wheel

LQR_STATE = ("pitch", "speed", "yaw_rate", "pitch_rate")
"""The state the two-wheeled LQR regulates (rad, m/s, rad/s, rad/s)."""

MIN_YAW_WEIGHT = 1e-3
"""The yaw-rate weight the design uses when the reward has none (a path's reward weighs the heading instead):
enough to keep the yaw rate regulated."""

PURSUIT_DISTANCE = 1.0
"""m along the path: where pure pursuit aims (the nearest of the observed lookahead points)."""


def linearization(params: two_wheel.TwoWheelParams) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of d/dt (φ, v, ψ̇, φ̇) ≈ A·s + B·(a_L, a_R) about the upright at rest, B per unit of action.

    The (φ, v, φ̇) block is the planar :func:`~segway_gym.sim.physics.linearization` of
    :meth:`~segway_gym.sim.two_wheel.TwoWheelParams.planar`, whose torque is the sum of the two; the yaw row
    is the difference's moment over the upright yaw inertia. A tyre mismatch (``wheel_radius_difference``) is
    left out of the design: its couplings are of the order of the camber δ/d, which the feedback absorbs."""
    params = params.replace(wheel_radius_difference=0.0)
    a_planar, b_planar = physics.linearization(params.planar())
    rows = [1, 2, 3]  # phi, x_dot, phi_dot of the planar state (x, phi, x_dot, phi_dot)
    order = [0, 1, 3]  # ... at these places of (pitch, speed, yaw_rate, pitch_rate)
    a = np.zeros((4, 4))
    b = np.zeros((4, 2))
    a[np.ix_(order, order)] = a_planar[np.ix_(rows, rows)]
    b[order, 0] = b[order, 1] = b_planar[rows, 0] * params.max_torque
    machine = two_wheel.model(params)
    yaw = machine.half_track_over_radius * params.max_torque / machine.yaw_upright
    b[2] = (-yaw, yaw)
    return a, b


def lqr_solution(task: TwoWheelTask) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)``: the discrete LQR gain (2, 4) at the task's dt for the reward's weights (module docstring), and
    the Riccati solution (4, 4), sᵀ·P·s the cost LQR pays from the error s = (φ, v − v_cmd, ψ̇ − ψ̇_cmd, φ̇)."""
    w = task.weights
    a, b = linearization(task.params)
    ad, bd = discretize(a, b, task.dt)
    q = np.diag([w.tilt_weight, w.speed_weight, max(w.yaw_rate_weight, MIN_YAW_WEIGHT), w.tilt_rate_weight])
    r = np.eye(2) * max(0.5 * w.torque_weight, 1e-9)  # a zero torque weight would make R singular
    p = scipy.linalg.solve_discrete_are(ad, bd, q, r)
    return np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad), p


def lqr_gain(task: TwoWheelTask) -> np.ndarray:
    """K (2, 4) of :func:`lqr_solution`."""
    return lqr_solution(task)[0]


def observation_batch(observation, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(obs, batch)``: a (size,) or (N, size) observation as float64, and as a (N, size) batch; a ValueError
    naming the shapes a two-wheeled controller takes otherwise."""
    obs = np.asarray(observation, dtype=np.float64)
    if obs.shape[-1:] != (size,) or obs.ndim not in (1, 2):
        raise ValueError(f"observation must have shape ({size},) or (N, {size}), got {obs.shape}")
    return obs, np.atleast_2d(obs)


class TwoWheelLQR:
    """LQR riding on the commands (``goal="ride"``) or on pure pursuit's (``goal="path"``): module docstring."""

    def __init__(self, task: TwoWheelTask, pursuit_distance: float = PURSUIT_DISTANCE):
        self.gain = lqr_gain(task)
        self.goal = task.goal
        self.path_speed = task.path.path_speed
        lookahead = np.asarray(task.path.lookahead)
        self.pursuit_column = 6 + 2 * int(np.argmin(np.abs(lookahead - pursuit_distance)))
        self.observation_size = task.observation_space().shape[0]

    def commands(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v_cmd, ψ̇_cmd) of a (N, C) batch: the observed commands, or pure pursuit's."""
        if self.goal == "ride":
            return obs[:, 4], obs[:, 5]
        forward, left = obs[:, self.pursuit_column], obs[:, self.pursuit_column + 1]
        curvature = 2.0 * left / np.maximum(forward * forward + left * left, 1e-6)
        return np.full(len(obs), self.path_speed), self.path_speed * curvature

    def __call__(self, observation) -> np.ndarray:
        obs, batch = observation_batch(observation, self.observation_size)
        speed_command, yaw_rate_command = self.commands(batch)
        error = np.column_stack([batch[:, 0], batch[:, 2] - speed_command, batch[:, 3] - yaw_rate_command,
                                 batch[:, 1]])
        action = np.clip(-(error @ self.gain.T), -1.0, 1.0).astype(np.float32)
        return action[0] if obs.ndim == 1 else action


class TwoWheelZero:
    """No torque on either wheel."""

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation)
        return np.zeros(obs.shape[:-1] + (2,), dtype=np.float32)
