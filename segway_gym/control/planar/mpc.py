"""Nonlinear model predictive control of the planar Segway: ``mpc`` (CasADi; the ``optimal`` extra).

At each step the controller plans the next ``horizon`` intervals of ``hold`` env steps each on the exact
model of the env (eq. 1.28, integrated by the env's own RK4 at its dt and substeps: the prediction is the
env's step, not an approximation of it), and applies the plan's first action. The plan minimises

    sum_k hold·[(s_k - s_ref)ᵀ Q (s_k - s_ref) + R·a_k²]  +  (s_N - s_ref)ᵀ P (s_N - s_ref)  +  w·e

over the actions a_0..a_{N-1} and one slack e >= 0, subject to

    |a_k| <= 1 (the motor limit),  |phi_k| <= tilt_limit - tilt_margin + e,
    |x_k|·tilt_limit/track_limit <= tilt_limit - tilt_margin + e   (k = 1..N).

Q and R are the task's own reward weights (the reward's quadratic cost, without its cap), s_ref the
command of a tracking task (a target x or a speed x_dot, held over the horizon), and P the Riccati
solution of LQR's design for the same cost (:func:`~segway_gym.control.planar.controllers.lqr_design`):
the cost LQR would still pay after the horizon, so that with no constraint active and ``hold = 1`` on the
linearised model the plan's first action *is* LQR's. The slack keeps every problem feasible (a start
nothing can recover still gets the best attempt), and ``excess_weight`` makes any excess far dearer than
the quadratic cost.

The problem is solved by sequential quadratic programming with a Gauss-Newton Hessian on the condensed
problem (the actions are the only variables; the states follow from the model, single shooting): each
iteration linearises the model along the current plan (CasADi's automatic differentiation) and solves one
dense QP of ``horizon + 1`` variables with DAQP, a dual active-set solver for small dense QPs. The plan of
the last step, shifted by one step, warm-starts the next, and ``iterations`` SQP iterations are run per
step (1: the real-time iteration of Diehl et al., 2005). A plan started afresh is seeded with LQR's
saturated closed loop and given ``start_iterations``.

Dual mode (``handover``): where LQR's own closed loop, predicted on the linear model, keeps every limit
with a reserve of motor torque (:func:`handover_rows`: Gilbert and Tan's maximal output admissible set, a
polyhedron checked by one matrix product), the controller hands over to LQR, the optimal controller
there; outside it, it plans. Most steps of a balancing episode are near the upright, so only recoveries
are planned.

A solve that fails (the QP solver reports no solution, or the plan is not finite), and, with a ``deadline``,
one that takes longer than it, falls back to LQR for that step; :attr:`NonlinearMPC.stats` counts the
solves, the fallbacks and the handovers, and keeps every solve's time.

A known action delay (``action_delay`` steps) is compensated by prediction: the controller remembers the
actions still in flight and plans from the state the model predicts for when this step's action takes
effect. The motor's lag is not modelled (its 20 ms at most shift the torque by a fraction of one step).
On a task with a noisy or biased sensor, :func:`mpc` puts the controller behind ``lqg``'s Kalman filter.
The derivation and its limits: ``docs/control.md``, "Model predictive control".
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from segway_gym.control.planar.controllers import ActionsInFlight, lqr_design
from segway_gym.envs.core.commands import STATE_COLUMNS
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.sim import physics
from segway_gym.sim.validation import integer, non_negative, positive

MODELS = ("nonlinear", "linear")
"""What the controller predicts with: the env's own nonlinear step, or the linearisation about the upright
(the zero-order-hold discretisation LQR is designed on)."""


@dataclass(frozen=True)
class MPCSettings:
    """The settings of :class:`NonlinearMPC`; each is checked, and a bad one is a ValueError naming it.

    >>> MPCSettings(horizon=20).horizon_seconds(0.01)
    0.4
    >>> MPCSettings(horizon=0)
    Traceback (most recent call last):
    ...
    ValueError: horizon must be an integer in [1, 500], got 0
    """

    horizon: int = 40
    """Intervals planned ahead (N)."""
    hold: int = 2
    """Env steps per interval: the action is held for hold·dt, and the plan spans horizon·hold·dt
    (0.8 s by default, four of the upright's unstable time constants, 1/5.2 s)."""
    iterations: int = 1
    """SQP iterations per step on the warm-started plan (1: the real-time iteration)."""
    start_iterations: int = 4
    """SQP iterations for a plan started afresh (from LQR's closed loop)."""
    tilt_margin: float = 0.01
    """rad: the planned tilt stays this far inside the tilt limit (the track limit gets the same margin,
    in the same units)."""
    excess_weight: float = 1e3
    """Cost per rad by which the plan exceeds its tilt (or track) constraint."""
    handover: bool = True
    """Hand over to LQR where its own closed loop keeps every limit (dual mode, :func:`handover_rows`)."""
    handover_reserve: float = 0.1
    """The share of the motor limit that LQR's predicted actions must leave unused for a handover."""
    deadline: float | None = None
    """s: a solve that takes longer falls back to LQR for that step (None: never; the default keeps an
    evaluation reproducible, since solve times vary from machine to machine)."""
    model: str = "nonlinear"
    """One of :data:`MODELS`."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "horizon", integer("horizon", self.horizon, 1, 500))
        set_(self, "hold", integer("hold", self.hold, 1, 100))
        set_(self, "iterations", integer("iterations", self.iterations, 1, 100))
        set_(self, "start_iterations", integer("start_iterations", self.start_iterations, 1, 100))
        set_(self, "tilt_margin", non_negative("tilt_margin", self.tilt_margin, 0.5, "rad"))
        set_(self, "excess_weight", positive("excess_weight", self.excess_weight, 1e9))
        set_(self, "handover_reserve", non_negative("handover_reserve", self.handover_reserve, 0.9))
        if not isinstance(self.handover, bool):
            raise ValueError(f"handover must be True or False, got {self.handover!r}")
        if self.deadline is not None:
            set_(self, "deadline", positive("deadline", self.deadline, 60.0, "s"))
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")

    def horizon_seconds(self, dt: float) -> float:
        """The time the plan spans at an env step of ``dt`` s."""
        return round(self.horizon * self.hold * dt, 12)


@dataclass
class SolveStats:
    """What :class:`NonlinearMPC` did since its last ``reset``: solves, fallbacks, handovers, solve times."""

    solves: int = 0
    """Steps on which a plan was solved."""
    failed: int = 0
    """Solves with no usable plan (LQR acted instead)."""
    late: int = 0
    """Solves slower than the deadline (LQR acted instead)."""
    handovers: int = 0
    """Steps in LQR's admissible set, where LQR acted by design."""
    solve_times: list = dataclasses.field(default_factory=list)
    """s, one per solve."""

    @property
    def fallbacks(self) -> int:
        return self.failed + self.late

    def as_dict(self) -> dict[str, float]:
        """The counts, and the median and 99th percentile of the solve times in ms (NaN without a solve)."""
        times = np.asarray(self.solve_times) * 1e3
        median, p99 = (np.median(times), np.percentile(times, 99)) if len(times) else (math.nan, math.nan)
        return {"mpc_solves": self.solves, "mpc_fallbacks": self.fallbacks, "mpc_failed": self.failed,
                "mpc_late": self.late, "mpc_handovers": self.handovers, "solve_ms_median": float(median),
                "solve_ms_p99": float(p99)}


def _casadi():
    try:
        import casadi
    except ImportError:
        raise ImportError('mpc needs CasADi: pip install "segway-gym[optimal]"') from None
    return casadi


class NonlinearMPC:
    """The planar Segway's nonlinear MPC (the module's docstring is its manual), as a batch policy.

    Called like every controller of :mod:`~segway_gym.control.planar.controllers`: a (4 + k,) observation
    gives a (1,) action, an (N, 4 + k) batch (N, 1), each row planned on its own. Stateful: it keeps each
    row's last plan and the actions in flight; ``reset(num_envs)`` starts new episodes (a call with a new
    batch size does too).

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
        self.gain, self.terminal_cost = design.gain, design.cost_to_go
        self.command = task.commands.kind
        self.delay = task.actuator.action_delay
        self.segway = physics.model(task.params)
        self.handover_rows = handover_rows(design, task, settings.tilt_margin, settings.handover_reserve)
        self._build(design)
        self.reset(1)

    # Building the problem ----------------------------------------------------------------------------------

    def _build(self, design) -> None:
        ca = _casadi()
        task, settings = self.task, self.settings
        n, hold = settings.horizon, settings.hold
        state, action, reference = ca.SX.sym("s", 4), ca.SX.sym("a"), ca.SX.sym("ref", 4)
        if settings.model == "nonlinear":
            after = tuple(state[i] for i in range(4))
            for _ in range(hold):
                after = physics.integrate(after, action * task.params.max_torque, task.dt, task.substeps,
                                          self.segway, sin=ca.sin, cos=ca.cos)
            after = ca.vertcat(*after)
        else:
            after = state
            for _ in range(hold):
                after = ca.mtimes(design.ad, after) + design.bd[:, 0] * action
        step = ca.Function("step", [state, action], [after])
        start, actions, target = ca.MX.sym("start", 4), ca.MX.sym("a", 1, n), ca.MX.sym("ref", 4)
        states = step.mapaccum("plan", n)(start, actions)  # (4, n): s_1 ... s_N
        errors = states - ca.repmat(target, 1, n)
        # The cost as a sum of squares r·r (Gauss-Newton): the stage terms of s_1..s_{N-1} and of the actions, and
        # the terminal term through P's Cholesky factor (P = Lᵀ·L). s_0's stage term is a constant, left out.
        stage = ca.DM(np.sqrt(hold * np.diag(design.q)))
        torque = math.sqrt(hold * float(design.r[0, 0]))
        factor = np.linalg.cholesky(self.terminal_cost + 1e-12 * np.eye(4)).T
        residual = ca.vertcat(ca.vec(ca.repmat(stage, 1, n - 1) * errors[:, :n - 1]), torque * actions.T,
                              ca.mtimes(ca.DM(factor), errors[:, n - 1]))
        scale = task.tilt_limit / task.track_limit  # the track's excess in the tilt's units
        limited = ca.vertcat(states[1, :].T, scale * states[0, :].T)  # (2n,): |row| <= limit + e
        linearise = ca.Function("linearise", [start, actions, target],
                                [residual, ca.jacobian(residual, actions), limited,
                                 ca.jacobian(limited, actions)]).expand()
        # A fresh plan's first guess: LQR's closed loop over the horizon, saturated at the motor limit.
        lqr_action = ca.fmin(1.0, ca.fmax(-1.0, -ca.dot(ca.DM(self.gain), state - reference)))
        loop = ca.Function("loop", [state, reference], [step(state, lqr_action), lqr_action])
        _, guessed = loop.mapaccum("loop_plan", n)(start, ca.repmat(target, 1, n))
        self._lqr_plan = ca.Function("lqr_plan", [start, target], [guessed]).expand()
        size = n + 1  # the actions' steps, then the slack
        qp = ca.conic("mpc_qp", "daqp", {"h": ca.Sparsity.dense(size, size), "a": ca.Sparsity.dense(4 * n, size)},
                      {"error_on_fail": False})
        limit = task.tilt_limit - settings.tilt_margin
        slack = ca.DM.ones(2 * n, 1)
        r, jacobian, rows, rows_jacobian = linearise(start, actions, target)
        # DAQP needs H positive definite: a tiny curvature for the slack and the actions.
        hessian = ca.diagcat(2.0 * ca.mtimes(jacobian.T, jacobian), ca.DM(0.0)) + 1e-8 * ca.DM.eye(size)
        gradient = ca.vertcat(2.0 * ca.mtimes(jacobian.T, r), settings.excess_weight)
        matrix = ca.vertcat(ca.horzcat(rows_jacobian, -slack), ca.horzcat(rows_jacobian, slack))
        inf = ca.DM.inf(2 * n, 1)
        solution = qp(h=hessian, g=gradient, a=matrix, lba=ca.vertcat(-inf, -limit - rows),
                      uba=ca.vertcat(limit - rows, inf), lbx=ca.vertcat(-1.0 - actions.T, 0.0),
                      ubx=ca.vertcat(1.0 - actions.T, ca.inf))
        change = solution["x"][:n]
        # One SQP iteration as one call, the QP inside it: CasADi's conversions of arrays to and from Python cost
        # more than the QP itself, so only the plan crosses. A failed QP leaves a non-finite step.
        self._sqp_step = ca.Function("sqp_step", [start, actions, target],
                                     [ca.fmin(1.0, ca.fmax(-1.0, actions + change.T)), ca.mmax(ca.fabs(change))])

    # Acting ------------------------------------------------------------------------------------------------

    def reset(self, num_envs: int = 1) -> None:
        """Start new episodes in a batch of ``num_envs``: no plans, nothing in flight, the counts cleared."""
        self.stats = SolveStats()
        self._plans = np.zeros((num_envs, self.settings.horizon))
        self._planning = np.zeros(num_envs, dtype=bool)  # whether the row's last step was planned
        self._age = np.zeros(num_envs, dtype=np.int64)  # env steps into the plan's first interval
        self._in_flight = ActionsInFlight(self.delay, num_envs)

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] < (5 if self.command else 4):
            raise ValueError(f"observation must have shape (4 + k,) or (N, 4 + k) (k >= 1 on a tracking task: "
                             f"the command), got {obs.shape}")
        batch = np.atleast_2d(obs)
        if len(batch) != len(self._plans):
            self.reset(len(batch))
        references = np.zeros((len(batch), 4))
        if self.command is not None:
            references[:, STATE_COLUMNS[self.command]] = batch[:, 4]
        states = self._predicted(batch[:, :4])
        errors = states - references
        actions = np.clip(-(errors @ self.gain), -1.0, 1.0)  # LQR's: where it takes over, and the fallback
        handed = np.zeros(len(batch), dtype=bool)
        if self.settings.handover:
            handed = np.max(np.abs(errors @ self.handover_rows.T), axis=1) <= 1.0
        self.stats.handovers += int(handed.sum())
        self._planning[handed] = False
        for row in np.flatnonzero(~handed):
            actions[row] = self._plan(row, states[row], references[row], actions[row])
        self._in_flight.push(actions)
        actions = actions.astype(np.float32).reshape(-1, 1)
        return actions[0] if obs.ndim == 1 else actions

    def _plan(self, row: int, state: np.ndarray, reference: np.ndarray, fallback: float) -> float:
        """Row ``row``'s action from a plan (``fallback``, LQR's, if the solve fails or is late)."""
        fresh = not self._planning[row]
        plan = np.array(self._lqr_plan(state, reference)).ravel() if fresh else self._plans[row]
        began = time.perf_counter()
        iterations = self.settings.start_iterations if fresh else self.settings.iterations
        plan = self._solve(state, reference, plan, iterations)
        took = time.perf_counter() - began
        self.stats.solves += 1
        self.stats.solve_times.append(took)
        late = self.settings.deadline is not None and took > self.settings.deadline
        if plan is None or late:
            self.stats.failed += plan is None
            self.stats.late += plan is not None
            self._planning[row] = False  # the next plan starts afresh
            return fallback
        if fresh:
            self._age[row] = 0
        self._planning[row] = True
        self._plans[row] = self._shifted(row, plan)
        return float(plan[0])

    def _predicted(self, states: np.ndarray) -> np.ndarray:
        """The (N, 4) states when this step's actions take effect: ``states`` moved through the actions in flight
        on the nominal model (the physics serves arrays as it serves floats)."""
        moved = tuple(states.T)
        for column in range(self.delay - 1, -1, -1):  # the oldest in flight first
            torque = self._in_flight.values[:, column] * self.task.params.max_torque
            moved = physics.integrate(moved, torque, self.task.dt, self.task.substeps, self.segway, sin=np.sin,
                                      cos=np.cos)
        return np.stack(moved, axis=1)

    def _shifted(self, row: int, plan: np.ndarray) -> np.ndarray:
        """The next step's first guess: the same plan while its first interval lasts (``hold`` env steps), then
        the plan one interval on, its last action repeated. (The first interval is then planned as a whole one
        from wherever the step falls in it: the plan's grid moves with time, a small mismatch RTI absorbs.)"""
        self._age[row] += 1
        if self._age[row] < self.settings.hold:
            return plan
        self._age[row] = 0
        return np.r_[plan[1:], plan[-1]]

    def _solve(self, state: np.ndarray, reference: np.ndarray, plan: np.ndarray, iterations: int):
        """The plan after ``iterations`` Gauss-Newton SQP iterations from ``plan``, or None if a QP failed."""
        for _ in range(iterations):
            solved, change = self._sqp_step(state, plan[None, :], reference)
            plan = np.asarray(solved).ravel()
            if not (np.all(np.isfinite(plan)) and math.isfinite(float(change))):
                return None
        return plan


def handover_rows(design, task: SegwayTask, tilt_margin: float, reserve: float) -> np.ndarray:
    """The rows H of LQR's admissible set {s: ``|H·s|`` <= 1 in every row}: the starts from which LQR's closed loop
    on the linear model, s_k = (Ad - Bd·K)^k·s, keeps ``|K·s_k|`` <= 1 - ``reserve`` (the motor limit with a
    reserve for what the linearisation misses), ``|phi_k|`` within the tilt limit less ``tilt_margin`` and
    ``|x_k|`` within the track limit, for every k until the closed loop has decayed a thousandfold (Gilbert and
    Tan's maximal output admissible set, truncated where its later rows can no longer bind).

    Without a position weight x takes no part in the design (its entry of K is 0), so the x rows are left out.
    """
    closed = design.ad - design.bd @ design.gain.reshape(1, 4)
    kept = slice(0, 4) if design.q[0, 0] > 0 else slice(1, 4)
    radius = max(abs(np.linalg.eigvals(closed[kept, kept])))
    steps = min(int(math.ceil(math.log(1e-3) / math.log(radius))) if radius > 0 else 1, 5000)
    limits = [(np.asarray(design.gain, dtype=np.float64), 1.0 - reserve),
              (np.array([0.0, 1.0, 0.0, 0.0]), task.tilt_limit - tilt_margin)]
    if kept.start == 0:
        limits.append((np.array([1.0, 0.0, 0.0, 0.0]), task.track_limit))
    rows, power = [], np.eye(4)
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


__all__ = ["MODELS", "MPCSettings", "NonlinearMPC", "SolveStats", "handover_rows", "mpc"]
