"""What every family's model predictive control shares: its settings, its solver and its memory of plans.

A family's MPC (:mod:`segway_gym.control.planar.mpc`, :mod:`segway_gym.control.two_wheel.mpc`) writes its
problem as CasADi expressions of the start, the plan's actions and the step's parameters (the reference it
tracks): a vector of residuals whose sum of squares is the cost, and a vector of constrained quantities with
their limits. This module solves it the same way for both:

* **Gauss-Newton SQP on the condensed problem** (:func:`sqp_step`): the actions are the only variables (the
  states follow from the model, single shooting); each iteration linearises the residuals and the
  constrained quantities along the current plan (CasADi's automatic differentiation), and solves one dense
  QP in the actions' change and one slack e >= 0::

      min  ‖r + J·Δ‖² + excess_weight·e
      s.t. -1 <= a + Δ <= 1,   |c + C·Δ| <= limit + e

  with DAQP, a dual active-set solver for small dense QPs. The slack keeps every problem feasible (a start
  nothing can recover from still gets the best attempt), and its weight makes any excess far dearer than
  the cost. The iteration, the QP inside it, is one compiled CasADi call: converting arrays between numpy and
  CasADi costs more than the QP, so only the plan crosses.
* **Receding horizon with warm starts** (:class:`RecedingHorizon`): each row of a batch keeps its last plan,
  shifted by one interval once ``hold`` steps of it have been applied, as the next step's first guess, and
  runs ``iterations`` SQP iterations on it (1: the real-time iteration of Diehl, Bock and Schlöder, 2005); a
  plan started afresh gets the family's first guess and ``start_iterations``. A solve that fails (a
  non-finite plan), or with a ``deadline`` one that takes longer, falls back to the family's LQR action for
  that step; :class:`SolveStats` counts the solves, the fallbacks and the handovers, and keeps each solve's time.

CasADi is needed for the solver only (``pip install "segway-gym[optimal]"``); the settings, the counts and what
an evaluation reports of them load without it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from segway_gym.errors import PolicyError
from segway_gym.sim.validation import integer, non_negative, positive

MODELS = ("nonlinear", "linear")
"""What an MPC predicts with: the env's own nonlinear step, or the linearisation about the upright (the
zero-order-hold discretisation LQR is designed on)."""


@dataclass(frozen=True)
class MPCSettings:
    """The settings of a family's MPC; each is checked, and a bad one is a ValueError naming it.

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
    """Env steps per interval: an action is held for hold·dt, and the plan spans horizon·hold·dt (0.8 s by
    default at the envs' 10 ms, four of the upright's unstable time constants, 1/5.2 s)."""
    iterations: int = 1
    """SQP iterations per step on the warm-started plan (1: the real-time iteration)."""
    start_iterations: int = 4
    """SQP iterations for a plan started afresh."""
    tilt_margin: float = 0.01
    """rad: the planned tilt stays this far inside the tilt limit (the other limits get the same margin, in the
    same units)."""
    excess_weight: float = 1e3
    """Cost per unit (rad of tilt) by which a plan exceeds its constraints."""
    handover: bool = True
    """Hand over to LQR where its own closed loop keeps every limit (dual mode; the planar MPC's, whose LQR is
    optimal there)."""
    handover_reserve: float = 0.1
    """The share of the motor limit that LQR's predicted actions must leave unused for a handover."""
    trust_radius: float = 0.5
    """The most an SQP iteration changes an action (a trust region): a full Gauss-Newton step on a plan that the
    linearisation describes badly (a long horizon on the unstable machine) can overshoot into a worse plan."""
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
        set_(self, "trust_radius", positive("trust_radius", self.trust_radius, 2.0))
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
    """What an MPC did since its last ``reset``: solves, fallbacks, handovers and solve times."""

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


def plans(policy) -> bool:
    """Whether ``policy`` solves a problem each step (an MPC: it keeps :class:`SolveStats`)."""
    return hasattr(getattr(policy, "stats", None), "as_dict")


def solver_metrics(policy) -> dict:
    """What a planning policy did in its last rollout (:meth:`SolveStats.as_dict`: its solves, its fallbacks to
    LQR, its solve times); nothing for a policy that does not plan."""
    return policy.stats.as_dict() if plans(policy) else {}


SOLVER_METRICS = ("mpc_fallbacks", "solve_ms_median", "solve_ms_p99")
"""What an evaluation's table shows of a planning policy's :func:`solver_metrics`."""


class MissingSolver(PolicyError, ImportError):
    """``mpc`` without CasADi (or without its DAQP plugin): an ImportError, and a PolicyError, so that a command line
    says it in one line, naming the extra that installs it."""


def casadi():
    """The CasADi module, or a :class:`MissingSolver` that says which extra installs it."""
    try:
        import casadi as ca
    except ImportError:
        raise MissingSolver('mpc needs CasADi: pip install "segway-gym[optimal]"') from None
    if not ca.has_conic("daqp"):  # the QP solver ships with CasADi's wheels from 3.7 on
        raise MissingSolver(f'mpc needs CasADi with its DAQP plugin, this is CasADi {ca.__version__}: '
                            f'pip install "segway-gym[optimal]"')
    return ca


def sqp_step(step, horizon: int, parameter_size: int, measure: Callable, limits, settings: MPCSettings):
    """One Gauss-Newton SQP iteration as a CasADi function ``(start, plan, parameters) -> (next plan, largest
    change)`` (the module docstring's QP).

    ``step`` is the model over one interval, a CasADi function (state, action) -> next state; ``measure(states,
    actions, parameters)`` gives, as CasADi expressions of the planned states (state size × horizon: s_1..s_N),
    the actions (action size × horizon) and the parameters, the cost's residuals and the constrained quantities,
    with ``|constrained| <= limits + e``; ``settings`` give the excess's weight and the trust radius. A failed QP
    leaves a non-finite plan.

    The Jacobians come from the structure of single shooting rather than from differentiating the whole
    rollout: each interval's own (A_k, B_k) = ∂s_{k+1}/∂(s_k, a_k), then dS/da by the recursion
    G_k = A_k·G_{k-1} + [0 … B_k … 0], then the chain rule through ``measure`` (whose terms each read one state).
    That is N small Jacobians and N matrix products instead of forward derivatives in every action's direction
    through the whole horizon: 5-10 times less arithmetic on the two-wheeled model.
    """
    ca = casadi()
    state_size, action_size = step.size1_in(0), step.size1_in(1)
    n = int(horizon)
    start, actions = ca.MX.sym("start", state_size), ca.MX.sym("a", action_size, n)
    parameters = ca.MX.sym("p", parameter_size)
    state, action = ca.SX.sym("s", state_size), ca.SX.sym("u", action_size)
    after = step(state, action)
    interval = ca.Function("interval", [state, action],
                           [after, ca.jacobian(after, state), ca.jacobian(after, action)])
    states, a_blocks, b_blocks = interval.mapaccum("rollout", n)(start, actions)
    sensitivity, blocks = ca.MX(state_size, action_size * n), []
    for k in range(n):  # G_k = A_k·G_{k-1} + B_k in the columns of a_k
        sensitivity = ca.mtimes(a_blocks[:, k * state_size:(k + 1) * state_size], sensitivity)
        sensitivity = sensitivity + ca.horzcat(ca.MX(state_size, action_size * k),
                                               b_blocks[:, k * action_size:(k + 1) * action_size],
                                               ca.MX(state_size, action_size * (n - k - 1)))
        blocks.append(sensitivity)
    d_states = ca.vertcat(*blocks)  # d vec(S)/d vec(a)
    planned = ca.MX.sym("S", state_size, n)
    residual_expr, limited_expr = measure(planned, actions, parameters)
    variables = ca.vec(actions)
    parts = ca.Function("measure", [planned, actions, parameters],
                        [residual_expr, ca.jacobian(residual_expr, ca.vec(planned)),
                         ca.jacobian(residual_expr, variables), limited_expr,
                         ca.jacobian(limited_expr, ca.vec(planned)), ca.jacobian(limited_expr, variables)])
    r, r_states, r_actions, rows, rows_states, rows_actions = parts(states, actions, parameters)
    # The linearisation as one expanded (SX) function, CasADi's virtual machine running scalar code; the dense
    # products after it stay matrix operations (as scalar code, JᵀJ alone would be most of the time).
    linearise = ca.Function("linearise", [start, actions, parameters],
                            [r, ca.mtimes(r_states, d_states) + r_actions, rows,
                             ca.mtimes(rows_states, d_states) + rows_actions]).expand()
    r, jacobian, rows, rows_jacobian = linearise(start, actions, parameters)
    size, count = variables.numel() + 1, rows.numel()
    # DAQP needs H positive definite: a tiny curvature for the slack and the actions.
    hessian = ca.diagcat(2.0 * ca.mtimes(jacobian.T, jacobian), ca.DM(0.0)) + 1e-8 * ca.DM.eye(size)
    gradient = ca.vertcat(2.0 * ca.mtimes(jacobian.T, r), settings.excess_weight)
    ones, inf = ca.DM.ones(count, 1), ca.DM.inf(count, 1)
    matrix = ca.vertcat(ca.horzcat(rows_jacobian, -ones), ca.horzcat(rows_jacobian, ones))
    limits = ca.DM(np.asarray(limits, dtype=np.float64).reshape(-1, 1))
    qp = ca.conic("mpc_qp", "daqp", {"h": ca.Sparsity.dense(size, size), "a": ca.Sparsity.dense(2 * count, size)},
                  {"error_on_fail": False})
    radius = settings.trust_radius
    solution = qp(h=hessian, g=gradient, a=matrix, lba=ca.vertcat(-inf, -limits - rows),
                  uba=ca.vertcat(limits - rows, inf), lbx=ca.vertcat(ca.fmax(-1.0 - variables, -radius), 0.0),
                  ubx=ca.vertcat(ca.fmin(1.0 - variables, radius), ca.inf))
    change = ca.reshape(solution["x"][:size - 1], action_size, n)
    return ca.Function("sqp_step", [start, actions, parameters],
                       [ca.fmin(1.0, ca.fmax(-1.0, actions + change)), ca.mmax(ca.fabs(change))])


class RecedingHorizon:
    """Each row's plan of a batch, warm-started from step to step and solved by an :func:`sqp_step` (the module
    docstring): ``act(row, start, parameters, fallback, first_guess)`` gives the row's actions for this step."""

    def __init__(self, settings: MPCSettings, step: Callable, action_size: int):
        self.settings, self.step, self.action_size = settings, step, int(action_size)
        self.reset(1)

    def reset(self, num_envs: int = 1) -> None:
        """New episodes in a batch of ``num_envs``: no plans, the counts cleared."""
        self.stats = SolveStats()
        self.plans = np.zeros((num_envs, self.action_size, self.settings.horizon))
        self.planning = np.zeros(num_envs, dtype=bool)  # whether the row's last step was planned
        self.age = np.zeros(num_envs, dtype=np.int64)  # env steps into the plan's first interval

    def hand_over(self, rows: np.ndarray) -> None:
        """Rows (a mask) where LQR acts this step by design: their next plan starts afresh."""
        self.stats.handovers += int(np.count_nonzero(rows))
        self.planning[rows] = False

    def act(self, row: int, start: np.ndarray, parameters: np.ndarray, fallback: np.ndarray,
            first_guess: Callable[[], np.ndarray]) -> np.ndarray:
        """Row ``row``'s actions (action size,) from its plan, or ``fallback`` (LQR's) if the solve fails or is late."""
        fresh = not self.planning[row]
        plan = np.asarray(first_guess()).reshape(self.action_size, -1) if fresh else self.plans[row]
        iterations = self.settings.start_iterations if fresh else self.settings.iterations
        began = time.perf_counter()
        plan = self.solve(start, parameters, plan, iterations)
        took = time.perf_counter() - began
        self.stats.solves += 1
        self.stats.solve_times.append(took)
        late = self.settings.deadline is not None and took > self.settings.deadline
        if plan is None or late:
            self.stats.failed += plan is None
            self.stats.late += plan is not None
            self.planning[row] = False
            return fallback
        if fresh:
            self.age[row] = 0
        self.planning[row] = True
        self.plans[row] = self._shifted(row, plan)
        return plan[:, 0]

    def solve(self, start: np.ndarray, parameters: np.ndarray, plan: np.ndarray, iterations: int):
        """The plan (action size × horizon) after ``iterations`` SQP iterations from ``plan``, or None if one failed."""
        for _ in range(iterations):
            try:
                solved, change = self.step(start, plan, parameters)
            except RuntimeError:  # CasADi refuses a QP that a diverged prediction made non-finite
                return None
            plan = np.asarray(solved).reshape(self.action_size, self.settings.horizon)
            if not (np.all(np.isfinite(plan)) and math.isfinite(float(change))):
                return None
        return plan

    def _shifted(self, row: int, plan: np.ndarray) -> np.ndarray:
        """The next step's first guess: the same plan while its first interval lasts (``hold`` env steps), then
        the plan one interval on, its last actions repeated. (The first interval is then planned as a whole one
        from wherever the step falls in it: the plan's grid moves with time, a mismatch the iterations absorb.)"""
        self.age[row] += 1
        if self.age[row] < self.settings.hold:
            return plan
        self.age[row] = 0
        return np.concatenate([plan[:, 1:], plan[:, -1:]], axis=1)


__all__ = ["MODELS", "MPCSettings", "MissingSolver", "RecedingHorizon", "SOLVER_METRICS", "SolveStats", "casadi",
           "plans", "solver_metrics", "sqp_step"]
