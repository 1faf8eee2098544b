"""Nonlinear model predictive control of the planar Segway: ``mpc`` (CasADi; the ``optimal`` extra).

At each step the controller plans the next ``horizon`` intervals of ``hold`` env steps each on the exact
model of the env (eq. 1.28, integrated by the env's own RK4 at its dt and substeps: the prediction is the
env's step, not an approximation of it), and applies the plan's first action. The plan minimises::

    sum_k hold·[(s_k - s_ref)ᵀ Q (s_k - s_ref) + R·a_k²]  +  (s_N - s_ref)ᵀ P (s_N - s_ref)  +  w·e

over the actions a_0..a_{N-1} and one slack e >= 0, subject to::

    |a_k| <= 1 (the motor limit),  |phi_k| <= tilt_limit - tilt_margin + e,
    |x_k|·tilt_limit/track_limit <= tilt_limit - tilt_margin + e   (k = 1..N).

Q and R are the task's own reward weights (the reward's quadratic cost, without its cap), s_ref the
command of a tracking task (a target x or a speed x_dot, held over the horizon), and P the Riccati
solution of LQR's design for the same cost (:func:`~segway_gym.control.planar.controllers.lqr_design`):
the cost LQR would still pay after the horizon, so that with no constraint active and ``hold = 1`` on the
linearised model the plan's first action *is* LQR's. The slack keeps every problem feasible (a start
nothing can recover still gets the best attempt), and ``excess_weight`` makes any excess far dearer than
the quadratic cost.

The problem is solved as :mod:`segway_gym.control.planning` solves every family's: Gauss-Newton SQP on the
condensed problem, one dense QP (DAQP) per iteration, warm-started from the last step's plan, ``iterations``
per step (1: the real-time iteration); a plan started afresh is seeded with LQR's saturated closed loop.

Dual mode (``handover``): where LQR's own closed loop, predicted on the linear model, keeps every limit
with a reserve of motor torque (:func:`handover_rows`: Gilbert and Tan's maximal output admissible set, a
polyhedron checked by one matrix product), the controller hands over to LQR, the optimal controller
there; outside it, it plans. Most steps of a balancing episode are near the upright, so only recoveries
are planned.

A solve that fails, or one later than a ``deadline``, falls back to LQR for that step, and
:attr:`NonlinearMPC.stats` counts the solves, the fallbacks and the handovers, with every solve's time.

The task's declared motor is in the model, as it is in ``lqr_delay``'s: a first-order lag
(``motor_time_constant``) makes the applied torque a fifth state, integrated exactly as the env does
(:func:`~segway_gym.sim.physics.integrate_lagged`), with ``lqr_delay``'s gain and cost-to-go through the lag
for the terminal cost and the handover; a delay of whole steps (``action_delay``) is compensated by
prediction: the controller remembers the actions in flight and the torque it commanded, and plans from
the state the model predicts for when this step's action takes effect. On a task with a noisy or biased
sensor, :func:`mpc` puts the controller behind ``lqg``'s Kalman filter. The derivation and its limits:
``docs/physics.md``, "Model predictive control (``mpc``)".
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from segway_gym.control.common import ActionsInFlight
from segway_gym.control.planar.controllers import DelayCompensatedLQR, lqr_design
from segway_gym.control.planning import MPCSettings, RecedingHorizon, casadi, sqp_step
from segway_gym.envs.core.commands import STATE_COLUMNS
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.sim import physics


class NonlinearMPC:
    """The planar Segway's nonlinear MPC (the module's docstring is its manual), as a batch policy.

    Called like every controller of :mod:`~segway_gym.control.planar.controllers`: a (4 + k,) observation
    gives a (1,) action, an (N, 4 + k) batch (N, 1), each row planned on its own. Stateful: it keeps each
    row's last plan, the actions in flight and the motor's torque; ``reset(num_envs)`` starts new episodes (a
    call with a new batch size does too).

    >>> policy = NonlinearMPC(SegwayTask(), MPCSettings(horizon=10))
    >>> action = policy(np.array([0.0, 0.3, 0.0, 0.0], dtype=np.float32))
    >>> action.shape, bool(action[0] > 0), policy.stats.solves
    ((1,), True, 1)
    """

    def __init__(self, task: SegwayTask | None = None, settings: MPCSettings | None = None):
        self.task = task = SegwayTask() if task is None else task
        self.settings = settings = MPCSettings() if settings is None else settings
        if not isinstance(settings, MPCSettings):
            raise ValueError(f"settings must be an MPCSettings, got {settings!r}")
        design = lqr_design(task)
        self.command = task.commands.kind
        self.delay = task.actuator.action_delay
        self.time_constant = task.actuator.motor_time_constant
        self.segway = physics.model(task.params)
        if self.time_constant > 0:
            if self.command is not None:
                raise ValueError("mpc models a lagging motor on the regulation tasks only: a tracking task needs "
                                 "motor_time_constant 0")
            # The motor's torque (action units) is a fifth state; LQR through the lag, without the delay (which
            # the prediction takes care of), gives the gain and the cost-to-go.
            undelayed = dataclasses.replace(task, actuator=dataclasses.replace(task.actuator, action_delay=0))
            lagged = DelayCompensatedLQR(undelayed)
            self.gain, self.terminal_cost, (ad, bd) = lagged.gain, lagged.cost_to_go, lagged.model
            self.lag_decay = lagged.lag_decay
        else:
            self.gain, self.terminal_cost, ad, bd = design.gain, design.cost_to_go, design.ad, design.bd
            self.lag_decay = None
        self.size = len(self.gain)
        self.handover_rows = handover_rows(ad, bd, self.gain, task, settings.tilt_margin, settings.handover_reserve,
                                           position=design.q[0, 0] > 0)
        self._build(design.q, float(design.r[0, 0]), ad, bd)
        self.reset(1)

    # Building the problem ----------------------------------------------------------------------------------

    def _build(self, q: np.ndarray, r: float, ad: np.ndarray, bd: np.ndarray) -> None:
        ca = casadi()
        task, settings = self.task, self.settings
        n, hold, size, full = settings.horizon, settings.hold, self.size, task.params.max_torque
        state, action, reference = ca.SX.sym("s", size), ca.SX.sym("a"), ca.SX.sym("ref", size)
        if settings.model == "nonlinear":
            after = tuple(state[i] for i in range(size))
            for _ in range(hold):
                if self.lag_decay is None:
                    after = physics.integrate(after, action * full, task.dt, task.substeps, self.segway,
                                              sin=ca.sin, cos=ca.cos)
                else:
                    *mechanics, torque = physics.integrate_lagged(
                        after[:4], after[4] * full, action * full, self.time_constant, task.dt, task.substeps,
                        self.segway, sin=ca.sin, cos=ca.cos)
                    after = (*mechanics, torque / full)
            after = ca.vertcat(*after)
        else:
            after = state
            for _ in range(hold):
                after = ca.mtimes(ad, after) + bd[:, 0] * action
        step = ca.Function("step", [state, action], [after])
        # The cost as a sum of squares r·r (Gauss-Newton): the stage terms of s_1..s_{N-1} and of the actions, and
        # the terminal term through P's Cholesky factor (P = Lᵀ·L). s_0's stage term is a constant, left out.
        stage = ca.DM(np.sqrt(hold * np.diag(q)))
        torque = math.sqrt(hold * r)
        factor = ca.DM(np.linalg.cholesky(self.terminal_cost + 1e-12 * np.eye(size)).T)
        scale = task.tilt_limit / task.track_limit  # the track's excess in the tilt's units

        def measure(states, actions, target):
            errors = states - ca.repmat(target, 1, n)  # the motor's torque has no reference: 0
            residual = ca.vertcat(ca.vec(ca.repmat(stage, 1, n - 1) * errors[:4, :n - 1]), torque * actions.T,
                                  ca.mtimes(factor, errors[:, n - 1]))
            return residual, ca.vertcat(states[1, :].T, scale * states[0, :].T)  # |limited| <= limit + e

        limits = np.full(2 * n, task.tilt_limit - settings.tilt_margin)
        self._horizon = RecedingHorizon(settings, sqp_step(step, n, size, measure, limits, settings), action_size=1)
        # A fresh plan's first guess: LQR's closed loop over the horizon, saturated at the motor limit.
        lqr_action = ca.fmin(1.0, ca.fmax(-1.0, -ca.dot(ca.DM(self.gain), state - reference)))
        loop = ca.Function("loop", [state, reference], [step(state, lqr_action), lqr_action])
        start, target = ca.MX.sym("start", size), ca.MX.sym("ref", size)
        _, guessed = loop.mapaccum("loop_plan", n)(start, ca.repmat(target, 1, n))
        self._lqr_plan = ca.Function("lqr_plan", [start, target], [guessed]).expand()

    # Acting ------------------------------------------------------------------------------------------------

    @property
    def stats(self):
        """What it did since the last reset (:class:`~segway_gym.control.planning.SolveStats`)."""
        return self._horizon.stats

    def reset(self, num_envs: int = 1) -> None:
        """Start new episodes in a batch of ``num_envs``: no plans, nothing in flight, no torque, the counts
        cleared."""
        self._horizon.reset(num_envs)
        self._in_flight = ActionsInFlight(self.delay, num_envs)
        self._torque = np.zeros(num_envs)  # the motor's applied torque (action units), followed through its lag

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] < (5 if self.command else 4):
            raise ValueError(f"observation must have shape (4 + k,) or (N, 4 + k) (k >= 1 on a tracking task: "
                             f"the command), got {obs.shape}")
        batch = np.atleast_2d(obs)
        if len(batch) != len(self._horizon.plans):
            self.reset(len(batch))
        references = np.zeros((len(batch), self.size))
        if self.command is not None:
            references[:, STATE_COLUMNS[self.command]] = batch[:, 4]
        states = self._predicted(batch[:, :4])
        errors = states - references
        actions = np.clip(-(errors @ self.gain), -1.0, 1.0)  # LQR's: where it takes over, and the fallback
        handed = np.zeros(len(batch), dtype=bool)
        if self.settings.handover:
            handed = np.max(np.abs(errors @ self.handover_rows.T), axis=1) <= 1.0
        self._horizon.hand_over(handed)
        for row in np.flatnonzero(~handed):
            guess = functools.partial(self._lqr_plan, states[row], references[row])
            actions[row] = self._horizon.act(row, states[row], references[row], actions[row:row + 1], guess)[0]
        command = self._in_flight.push(actions)  # what the motor gets during this step
        if self.lag_decay is not None:
            self._torque = command + (self._torque - command) * self.lag_decay
        actions = actions.astype(np.float32).reshape(-1, 1)
        return actions[0] if obs.ndim == 1 else actions

    def _predicted(self, states: np.ndarray) -> np.ndarray:
        """The (N, size) states when this step's actions take effect: ``states`` (and the motor's torque, if it
        lags) moved through the actions in flight on the nominal model (the physics serves arrays as floats)."""
        full = self.task.params.max_torque
        moved, torque = tuple(states.T), self._torque * full
        for column in range(self.delay - 1, -1, -1):  # the oldest in flight first
            command = self._in_flight.values[:, column] * full
            if self.lag_decay is None:
                moved = physics.integrate(moved, command, self.task.dt, self.task.substeps, self.segway, sin=np.sin,
                                          cos=np.cos)
            else:
                *moved, torque = physics.integrate_lagged(moved, torque, command, self.time_constant, self.task.dt,
                                                          self.task.substeps, self.segway, sin=np.sin, cos=np.cos)
        columns = list(moved) + ([torque / full] if self.lag_decay is not None else [])
        return np.stack(columns, axis=1)


def handover_rows(ad: np.ndarray, bd: np.ndarray, gain: np.ndarray, task: SegwayTask, tilt_margin: float,
                  reserve: float, position: bool = True) -> np.ndarray:
    """The rows H of LQR's admissible set {s: ``|H·s|`` <= 1 in every row}: the states from which LQR's closed loop
    on the linear model (``ad``, ``bd``, ``gain``; the state (x, phi, x_dot, phi_dot), and the motor's torque
    after them if it lags), s_k = (Ad - Bd·K)^k·s, keeps ``|K·s_k|`` <= 1 - ``reserve`` (the motor limit with a
    reserve for what the linearisation misses), ``|phi_k|`` within the tilt limit less ``tilt_margin`` and
    ``|x_k|`` within the track limit, for every k until the closed loop has decayed a thousandfold (Gilbert and
    Tan's maximal output admissible set, truncated where its later rows can no longer bind).

    Without a ``position`` weight x takes no part in the design (its entry of K is 0), so the x rows are left out.
    """
    size = len(gain)
    closed = ad - bd @ np.asarray(gain, dtype=np.float64).reshape(1, size)
    kept = slice(0, size) if position else slice(1, size)
    radius = max(abs(np.linalg.eigvals(closed[kept, kept])))
    steps = min(int(math.ceil(math.log(1e-3) / math.log(radius))) if radius > 0 else 1, 5000)
    unit = np.eye(size)
    limits = [(np.asarray(gain, dtype=np.float64), 1.0 - reserve), (unit[1], task.tilt_limit - tilt_margin)]
    if position:
        limits.append((unit[0], task.track_limit))
    rows, power = [], np.eye(size)
    for _ in range(steps + 1):
        rows += [row @ power / bound for row, bound in limits]
        power = closed @ power
    return np.array(rows)


def mpc(task: SegwayTask | None = None, settings: MPCSettings | None = None):
    """``mpc`` for ``task``'s nominal machine: :class:`NonlinearMPC`, behind ``lqg``'s Kalman filter when the task's
    sensor is noisy or biased (:class:`~segway_gym.control.planar.estimation.FilteredPolicy`)."""
    task = SegwayTask() if task is None else task
    controller = NonlinearMPC(task, settings)
    if not task.sensor.enabled:
        return controller
    from segway_gym.control.planar.estimation import FilteredPolicy

    return FilteredPolicy(controller, task.env_kwargs())


__all__ = ["NonlinearMPC", "handover_rows", "mpc"]
