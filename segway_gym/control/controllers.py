"""Baseline controllers: LQR, PD, zero and random.

Every controller is a callable from observation(s) to action(s): a (4,)
observation gives a (1,) action, an (N, 4) batch gives (N, 1). Actions are the
env's normalised torque a = u / max_torque, saturated to [-1, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from segway_gym.envs.task import SegwayTask
from segway_gym.sim import physics


def _as_batch(observation) -> tuple[np.ndarray, bool]:
    obs = np.asarray(observation, dtype=np.float64)
    if obs.shape[-1:] != (4,) or obs.ndim not in (1, 2):
        raise ValueError(f"observation must have shape (4,) or (N, 4), got {obs.shape}")
    return np.atleast_2d(obs), obs.ndim == 1


def _shape_action(action: np.ndarray, single: bool) -> np.ndarray:
    action = np.clip(action, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
    return action[0] if single else action


class LinearStateFeedback:
    """a = clip(-K·s, -1, 1) for a gain K of shape (4,) in action units per state unit."""

    def __init__(self, gain):
        self.gain = np.asarray(gain, dtype=np.float64).reshape(4)

    def __call__(self, observation) -> np.ndarray:
        obs, single = _as_batch(observation)
        return _shape_action(-(obs @ self.gain), single)


def discretize(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: expm([[A, B], [0, 0]]·dt) = [[Ad, Bd], [0, I]]."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    exp = scipy.linalg.expm(block * dt)
    return exp[:n, :n], exp[:n, n:]


@dataclass(frozen=True)
class LQRDesign:
    """What :func:`lqr_design` computed: the models, the weights, the gain and closed loop."""

    a: np.ndarray  # continuous-time A (state order x, phi, x_dot, phi_dot)
    b: np.ndarray  # continuous-time B, per unit of normalised action
    ad: np.ndarray
    bd: np.ndarray
    q: np.ndarray
    r: np.ndarray
    gain: np.ndarray  # K, shape (4,): a = -K·s
    closed_loop_eigenvalues: np.ndarray  # of Ad - Bd·K, all inside the unit circle


def lqr_design(task: SegwayTask | None = None) -> LQRDesign:
    """Discrete-time LQR at the env's dt that minimises the reward's own cost.

    The reward's per-step cost is s^T Q s + a^T R a with Q = diag(position,
    tilt, velocity, tilt_rate weights) and R = torque_weight (a = u/max_torque),
    so the gain comes from the discrete Riccati equation for exactly that cost
    and the ZOH-discretised linearisation about the upright.
    """
    task = SegwayTask() if task is None else task
    w = task.weights
    a, b_per_newton_metre = physics.linearization(task.params)
    b = b_per_newton_metre * task.params.max_torque
    ad, bd = discretize(a, b, task.dt)
    q = np.diag([w.position_weight, w.tilt_weight, w.velocity_weight, w.tilt_rate_weight])
    # A zero torque weight would make R singular; a tiny floor keeps the problem well posed.
    r = np.array([[max(w.torque_weight, 1e-9)]])
    p = scipy.linalg.solve_discrete_are(ad, bd, q, r)
    gain = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad).reshape(4)
    eig = np.linalg.eigvals(ad - bd @ gain.reshape(1, 4))
    return LQRDesign(a, b, ad, bd, q, r, gain, eig)


def lqr(task: SegwayTask | None = None) -> LinearStateFeedback:
    """The LQR policy for ``task`` (default task if None), saturated at the motor limit."""
    return LinearStateFeedback(lqr_design(task).gain)


def pd(task: SegwayTask | None = None, tilt_gain: float = 3.0, tilt_rate_gain: float = 0.5,
       position_gain: float = 0.2, velocity_gain: float = 0.4) -> LinearStateFeedback:
    """A hand-tuned PD controller on tilt and position (action units per rad, m...).

    Leaning forward (phi > 0) needs the wheel driven forward (positive torque)
    to get back under the body; the position terms have the sign a Segway
    needs: to come back to x = 0 it first has to lean towards it, so the wheel
    briefly moves away (non-minimum phase), hence a positive position gain.
    """
    del task  # the gains are in action units and do not depend on the machine
    return LinearStateFeedback([-position_gain, -tilt_gain, -velocity_gain, -tilt_rate_gain])


class ZeroPolicy:
    """No torque: the Segway falls."""

    def __call__(self, observation) -> np.ndarray:
        obs, single = _as_batch(observation)
        return _shape_action(np.zeros(len(obs)), single)


class RandomPolicy:
    """Uniform random actions in [-1, 1] from its own seeded generator."""

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def __call__(self, observation) -> np.ndarray:
        obs, single = _as_batch(observation)
        return _shape_action(self.rng.uniform(-1.0, 1.0, len(obs)), single)
