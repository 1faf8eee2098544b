"""Baseline controllers: LQR, LQR through a known motor lag and delay, PD, zero and random.

Every controller is a callable from observation(s) to action(s): a (4 + k,)
observation gives a (1,) action, an (N, 4 + k) batch gives (N, 1); the
controllers read the state part, the first four columns. Actions are the env's
normalised torque a = u / max_torque, saturated to [-1, 1]. A controller with
memory (:class:`DelayCompensatedLQR`) also has ``reset(num_envs)``, which the
evaluation calls at the start of every batch of episodes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from segway_gym.control.common import ActionsInFlight, discretize
from segway_gym.envs.core.commands import STATE_COLUMNS
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.sim import physics

Policy = Callable[[np.ndarray], np.ndarray]
"""What every evaluation takes: a callable from a (N, 4 + k) batch of observations to (N, 1) actions (or
one (4 + k,) observation to a (1,) action); it may have ``reset(num_envs)`` and ``observation_size``."""


def _as_batch(observation) -> tuple[np.ndarray, bool]:
    """The (N, 4) state part of one observation or a batch, and whether it was one."""
    obs = np.asarray(observation, dtype=np.float64)
    if obs.ndim not in (1, 2) or obs.shape[-1] < 4:
        raise ValueError(f"observation must have shape (4 + k,) or (N, 4 + k), got {obs.shape}")
    return np.atleast_2d(obs)[:, :4], obs.ndim == 1


def _shape_action(action: np.ndarray, single: bool) -> np.ndarray:
    action = np.clip(action, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
    return action[0] if single else action


class LinearStateFeedback:
    """a = clip(-K·(s - s_ref), -1, 1) for a gain K of shape (4,) in action units per state unit.

    ``command``: None (s_ref = 0), or a tracking task's kind (``"position"``, ``"velocity"``): then s_ref
    holds the command of observation column 4 in the x or the x_dot place, and 0 elsewhere.
    """

    def __init__(self, gain, command: str | None = None):
        self.gain = np.asarray(gain, dtype=np.float64).reshape(4)
        if command not in (None, *STATE_COLUMNS):
            raise ValueError(f"command must be None or one of {tuple(STATE_COLUMNS)}, got {command!r}")
        self.command = command

    def __call__(self, observation) -> np.ndarray:
        obs, single = _as_batch(observation)
        if self.command is not None:
            full = np.atleast_2d(np.asarray(observation, dtype=np.float64))
            if full.shape[1] < 5:
                raise ValueError(f"a tracking controller needs the command in observation column 4, "
                                 f"got shape {full.shape}")
            obs = obs.copy()
            obs[:, STATE_COLUMNS[self.command]] -= full[:, 4]
        return _shape_action(-(obs @ self.gain), single)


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
    cost_to_go: np.ndarray  # P, (4, 4): the Riccati solution, sᵀ·P·s the cost LQR pays from s (0 in x's row and
    # column when x drops out of the design)


def lqr_design(task: SegwayTask | None = None) -> LQRDesign:
    """Discrete-time LQR at the env's dt that minimises the reward's own cost.

    The reward's per-step cost is s^T Q s + a^T R a with Q = diag(position,
    tilt, velocity, tilt_rate weights) and R = torque_weight (a = u/max_torque),
    so the gain comes from the discrete Riccati equation for exactly that cost
    and the ZOH-discretised linearisation about the upright.

    A tracking task's cost measures the error to its reference, s - s_ref, and
    every s_ref it commands (at rest at a target x, or upright at a constant
    x_dot) is an equilibrium of the linear model with zero torque, so the same
    gain regulates the error. Without a position weight (riding at a speed, x
    does not matter) x drops out: the design is then on (phi, x_dot, phi_dot)
    alone, where x, which no other state depends on, cannot spoil the Riccati
    equation, and K's x entry is 0.
    """
    task = SegwayTask() if task is None else task
    w = task.weights
    a, b_per_newton_metre = physics.linearization(task.params)
    b = b_per_newton_metre * task.params.max_torque
    ad, bd = discretize(a, b, task.dt)
    q = np.diag([w.position_weight, w.tilt_weight, w.velocity_weight, w.tilt_rate_weight])
    # A zero torque weight would make R singular; a tiny floor keeps the problem well posed.
    r = np.array([[max(w.torque_weight, 1e-9)]])
    kept = slice(0, 4) if w.position_weight > 0 else slice(1, 4)
    p = scipy.linalg.solve_discrete_are(ad[kept, kept], bd[kept], q[kept, kept], r)
    gain = np.zeros(4)
    gain[kept] = np.linalg.solve(r + bd[kept].T @ p @ bd[kept], bd[kept].T @ p @ ad[kept, kept]).reshape(-1)
    eig = np.linalg.eigvals(ad - bd @ gain.reshape(1, 4))
    cost_to_go = np.zeros((4, 4))
    cost_to_go[kept, kept] = p
    return LQRDesign(a, b, ad, bd, q, r, gain, eig, cost_to_go)


def lqr(task: SegwayTask | None = None) -> LinearStateFeedback:
    """The LQR policy for ``task`` (default task if None), saturated at the motor limit; on a tracking task
    it regulates the error to the command (:func:`lqr_design`)."""
    task = SegwayTask() if task is None else task
    return LinearStateFeedback(lqr_design(task).gain, task.commands.kind)


def delayed_model(design: LQRDesign, time_constant: float, delay: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)`` of the linear model with the motor in it, per step, in action units.

    State: the 4 mechanical states, then the applied torque u (if ``time_constant`` > 0;
    du/dt = (c - u)/time_constant), then the ``delay`` actions still in flight,
    a_{t-1} ... a_{t-delay}. Input: this step's action a_t. The command c_t is
    a_{t-delay}, held over the step, so the lag's discretisation is exact (ZOH).
    """
    if time_constant > 0:
        a = np.zeros((5, 5))
        a[:4, :4], a[:4, 4], a[4, 4] = design.a, design.b[:, 0], -1.0 / time_constant
        b = np.zeros((5, 1))
        b[4, 0] = 1.0 / time_constant
        ad_motor, bd_motor = discretize(a, b, dt)
    else:
        ad_motor, bd_motor = design.ad, design.bd
    n = len(ad_motor)
    size = n + delay
    ad, bd = np.zeros((size, size)), np.zeros((size, 1))
    ad[:n, :n] = ad_motor
    if delay:
        ad[:n, size - 1:] = bd_motor  # c_t = a_{t-delay}, the oldest action in flight
        bd[n, 0] = 1.0  # a_t enters the shift register...
        for j in range(1, delay):
            ad[n + j, n + j - 1] = 1.0  # ...and moves one place each step
    else:
        bd[:n] = bd_motor
    return ad, bd


class DelayCompensatedLQR:
    """LQR for a motor with a known first-order lag and a known delay of whole steps.

    The design is the discrete LQR of :func:`delayed_model` with the reward's own
    cost (Q on the mechanical state, R on the action), so it is optimal for the
    linearised machine with that motor, as plain LQR is for an instant one. The
    controller knows what it commanded, so it keeps, per env, the actions still
    in flight and the motor's torque (the lag run on the commands it applied),
    and feeds them back with the observed state: no observer is needed for
    them. Torque noise and sensor noise are not modelled. Stateful: ``reset``
    clears its memory (a call with a new batch size resets it too).
    """

    def __init__(self, task: SegwayTask):
        if task.commands.enabled:
            raise ValueError("lqr_delay regulates to the origin; for a tracking task use lqr or pid")
        design = lqr_design(task)
        actuator = task.actuator
        self.delay = actuator.action_delay
        self.lag_decay = math.exp(-task.dt / actuator.motor_time_constant) if actuator.motor_time_constant > 0 else None
        ad, bd = delayed_model(design, actuator.motor_time_constant, self.delay, task.dt)
        q = np.zeros((len(ad), len(ad)))
        q[:4, :4] = design.q
        p = scipy.linalg.solve_discrete_are(ad, bd, q, design.r)
        self.gain = np.linalg.solve(design.r + bd.T @ p @ bd, bd.T @ p @ ad).reshape(-1)
        self.closed_loop_eigenvalues = np.linalg.eigvals(ad - bd @ self.gain.reshape(1, -1))
        self.model, self.cost_to_go = (ad, bd), p  # the design's model and its Riccati solution
        self.reset(1)

    def reset(self, num_envs: int = 1) -> None:
        self._in_flight = ActionsInFlight(self.delay, num_envs)
        self._torque = np.zeros(num_envs)  # the motor's applied torque, in action units

    def __call__(self, observation) -> np.ndarray:
        obs, single = _as_batch(observation)
        if len(obs) != len(self._torque):
            self.reset(len(obs))
        feedback = np.concatenate([self._plant_state(obs), self._in_flight.values], axis=1)
        action = np.clip(-(feedback @ self.gain), -1.0, 1.0)
        self._advance(self._in_flight.push(action))  # what the motor gets this step
        return _shape_action(action, single)

    def _plant_state(self, obs: np.ndarray) -> np.ndarray:
        """What the gain multiplies besides the actions in flight: the (N, 4) state read, and the motor's
        torque if it lags."""
        return np.concatenate([obs, self._torque[:, None]], axis=1) if self.lag_decay is not None else obs

    def _advance(self, command: np.ndarray) -> None:
        """Follow the motor through this step's (N,) commands."""
        if self.lag_decay is not None:
            self._torque = command + (self._torque - command) * self.lag_decay


def lqr_delay(task: SegwayTask | None = None) -> DelayCompensatedLQR:
    """:class:`DelayCompensatedLQR` for ``task``'s nominal machine and its actuator's lag and delay."""
    return DelayCompensatedLQR(SegwayTask() if task is None else task)


def pd(task: SegwayTask | None = None, tilt_gain: float = 3.0, tilt_rate_gain: float = 0.5,
       position_gain: float = 0.2, velocity_gain: float = 0.4) -> LinearStateFeedback:
    """A hand-tuned PD controller on tilt and position (action units per rad, m...).

    Leaning forward (phi > 0) needs the wheel driven forward (positive torque)
    to get back under the body; the position terms have the sign a Segway
    needs: to come back to x = 0 it first has to lean towards it, so the wheel
    briefly moves away (non-minimum phase), hence a positive position gain.

    On a tracking task it acts on the error to the command, as :func:`lqr` does
    (without a position weight, as on ``SegwayVelocity-v0``, the position gain is 0).
    """
    task = SegwayTask() if task is None else task
    if task.commands.enabled and task.weights.position_weight == 0:
        position_gain = 0.0
    return LinearStateFeedback([-position_gain, -tilt_gain, -velocity_gain, -tilt_rate_gain], task.commands.kind)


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
