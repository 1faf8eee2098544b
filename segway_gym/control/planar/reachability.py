"""Which starts can be balanced at all: the region of attraction's physical limit, and a linear bound.

evaluate.py maps each policy's region of attraction over starts (phi0, phi_dot0)
with x0 = x_dot0 = 0. Two references say how much of that map any policy could
cover:

* :func:`linear_bound`, for the linearised machine: its one unstable mode
  z = w·s (w the left eigenvector of the eigenvalue lambda > 0) obeys
  dz/dt = lambda·z + (w·B)·u, so with ``|u|`` <= max_torque it can be brought back
  only if ``|z|`` < ``|w·B|``·max_torque/lambda. It ignores the tilt and track limits
  and the nonlinearity, so it is an estimate, not a bound on the real machine.
* :func:`recovery_limit`, for the real one: a start is recoverable when a torque
  history within the motor limit keeps ``|phi|`` <= tilt_limit and ``|x|`` <= track_limit
  at every step and brings the Segway to rest upright (phi = x_dot = phi_dot = 0,
  anywhere on the track, where zero torque holds it for ever). The starts LQR
  balances are recoverable by LQR's own episode. From every other start a
  trajectory optimisation (:class:`RecoveryPlanner`, CasADi and IPOPT, on the
  env's own RK4 step) searches for a recovery, and the env itself then checks
  each plan it finds: :class:`PlanTracker` follows the plan with LQR feedback
  around it, then balances with LQR, for the whole episode. A start counts only
  if such an episode succeeds, so every start in the limit is proven
  recoverable. A start the optimiser finds no plan for may still be recoverable
  (the problem is not convex), so the limit is exact where it says yes and an
  estimate where it says no. As a check on those answers, the planner also runs
  from the starts LQR balances next to the edge of its region, whose answer is
  known to be yes (:attr:`LimitMap.agreement`).

CasADi is needed for :class:`RecoveryPlanner` only (``pip install "segway-gym[optimal]"``).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from segway_gym.control.planar.controllers import lqr_design
from segway_gym.envs.core.contract import MAX_EPISODE_STEPS
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.sim import physics

LIMIT_FILE = Path(__file__).with_name("data") / "recovery_limit.npz"
"""The packaged limit for evaluate.py's default map (Segway-v0, 41 x 41, ``|phi0|`` <= 0.5, ``|phi_dot0|`` <= 2.5)."""


# The linear estimate --------------------------------------------------------------------------------------

def linear_bound(task: SegwayTask, tilts: np.ndarray, tilt_rates: np.ndarray) -> np.ndarray:
    """Whether the linearised machine's unstable mode can be brought back, over the grid (bool, shape
    (len(tilt_rates), len(tilts)), like evaluate.py's maps), from (phi0, phi_dot0) with x0 = x_dot0 = 0."""
    a, b = physics.linearization(task.params)
    eigenvalues, left = np.linalg.eig(a.T)  # left eigenvectors of A are eigenvectors of A^T
    unstable = int(np.argmax(eigenvalues.real))
    rate, w = float(eigenvalues[unstable].real), left[:, unstable].real
    phi0, phi_dot0 = np.meshgrid(tilts, tilt_rates)
    mode = w[1] * phi0 + w[3] * phi_dot0
    return np.abs(mode) < abs(float(w @ b[:, 0])) * task.params.max_torque / rate


# Planning a recovery ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Plan:
    """A planned recovery: ``torques`` (N·m, one per planning step of ``hold`` env steps), the planned
    ``states`` at the planning steps (N + 1, 4), and ``excess``: how far the plan had to exceed the
    limits (rad; <= 0 means it keeps them all, with the planner's margin to spare)."""

    torques: np.ndarray
    states: np.ndarray
    excess: float
    hold: int

    @property
    def feasible(self) -> bool:
        return self.excess <= 0.0


class RecoveryPlanner:
    """Trajectory optimisation of a recovery from a start (direct multiple shooting, CasADi + IPOPT).

    The problem is min-max: minimise e such that, at every planning step,
    ``|phi|`` <= tilt_limit - margin + e, ``|x|``·tilt_limit/track_limit <= the same, and at the
    horizon ``|phi|``, ``|x_dot|``/5 and ``|phi_dot|``/5 <= rest_tolerance + e, with
    ``|u|`` <= (1 - torque_reserve)·max_torque.
    It is always feasible, so IPOPT returns a best attempt even where no recovery
    exists; e <= 0 means a plan that keeps every limit. Each planning step holds
    the torque for ``hold`` env steps and integrates them as one RK4 step of
    hold·dt (the env's own :func:`~segway_gym.sim.physics.rk4_step`, with CasADi's
    sin and cos): the plan is then checked in the env itself (:class:`PlanTracker`).
    The margin and the torque reserve leave room for the feedback that follows
    the plan there. The initial guesses are "full torque one way for a while, then
    LQR" for several durations, each simulated; IPOPT starts from the best.
    """

    def __init__(self, task: SegwayTask | None = None, horizon: float = 4.0, hold: int = 2, margin: float = 1e-4,
                 torque_reserve: float = 0.03, rest_tolerance: float = 0.01, max_iter: int = 150):
        import casadi as ca

        self.task = task = SegwayTask() if task is None else task
        self.hold, self.margin, self.rest_tolerance = int(hold), float(margin), float(rest_tolerance)
        self.steps = int(round(horizon / (task.dt * self.hold)))
        if self.steps < 1:
            raise ValueError(f"horizon must be at least hold·dt ({self.hold * task.dt} s), got {horizon}")
        self.segway = physics.model(task.params)
        self.max_torque = task.params.max_torque * (1.0 - torque_reserve)
        self.gain = lqr_design(task).gain
        n, step = self.steps, task.dt * self.hold
        states, torques, excess = ca.SX.sym("s", 4, n + 1), ca.SX.sym("u", n), ca.SX.sym("e")
        start = ca.SX.sym("start", 4)
        limit = task.tilt_limit - self.margin
        scale = task.tilt_limit / task.track_limit  # track excess measured in tilt's units
        constraints, lower, upper = [states[:, 0] - start], [0.0] * 4, [0.0] * 4
        for k in range(n):
            after = physics.rk4_step(tuple(states[i, k] for i in range(4)), torques[k], step, self.segway,
                                     sin=ca.sin, cos=ca.cos)
            constraints.append(ca.vertcat(*after) - states[:, k + 1])
            lower += [0.0] * 4
            upper += [0.0] * 4
        for row in (states[1, 1:].T, scale * states[0, 1:].T):  # |row| <= limit + e
            constraints += [row - excess, row + excess]
            lower += [-math.inf] * n + [-limit] * n
            upper += [limit] * n + [math.inf] * n
        rest = ca.vertcat(states[1, n], states[2, n] / 5.0, states[3, n] / 5.0)  # |rest| <= tolerance + e
        constraints += [rest - excess, rest + excess]
        lower += [-math.inf] * 3 + [-self.rest_tolerance] * 3
        upper += [self.rest_tolerance] * 3 + [math.inf] * 3
        variables = ca.vertcat(ca.vec(states), torques, excess)
        # The tiny torque term picks one plan among equals; the excess is what is minimised.
        objective = excess + 1e-7 * ca.sumsqr(torques / self.max_torque)
        self._solver = ca.nlpsol("recovery", "ipopt",
                                 {"x": variables, "p": start, "f": objective, "g": ca.vertcat(*constraints)},
                                 {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                  "ipopt.max_iter": int(max_iter), "ipopt.tol": 1e-8})
        self._lbg, self._ubg = np.array(lower), np.array(upper)
        self._lbx = np.r_[np.full(4 * (n + 1), -np.inf), np.full(n, -self.max_torque), -np.inf]
        self._ubx = np.r_[np.full(4 * (n + 1), np.inf), np.full(n, self.max_torque), np.inf]

    def _guess(self, start, switch: int, sign: float) -> tuple[np.ndarray, np.ndarray]:
        """The planning model's states and torques under "sign·max for ``switch`` steps, then LQR"."""
        step, full = self.task.dt * self.hold, self.task.params.max_torque
        state, states, torques = tuple(float(v) for v in start), [tuple(start)], []
        for k in range(self.steps):
            if k < switch:
                torque = sign * self.max_torque
            else:  # LQR, saturated at the planner's torque limit
                torque = max(-self.max_torque, min(self.max_torque, -float(self.gain @ np.asarray(state)) * full))
            state = physics.rk4_step(state, torque, step, self.segway)
            if not all(math.isfinite(v) and abs(v) < 1e3 for v in state):
                state = tuple(max(-1e3, min(1e3, v)) if math.isfinite(v) else 1e3 for v in state)
            states.append(state)
            torques.append(torque)
        return np.array(states), np.array(torques)

    def _excess(self, states: np.ndarray) -> float:
        """The e of a planned trajectory (see the class): <= 0 when it keeps every limit."""
        task, n = self.task, self.steps
        worst = max(np.max(np.abs(states[1:, 1])), np.max(np.abs(states[1:, 0])) * task.tilt_limit / task.track_limit)
        rest = max(abs(states[n, 1]), abs(states[n, 2]) / 5.0, abs(states[n, 3]) / 5.0)
        return float(max(worst - (task.tilt_limit - self.margin), rest - self.rest_tolerance))

    def plan(self, start) -> Plan:
        """The best recovery the optimiser finds from ``start`` (x, phi, x_dot, phi_dot)."""
        start = np.asarray(start, dtype=np.float64)
        best = None
        for sign in (1.0, -1.0):
            for switch in range(0, self.steps // 2, 3):
                states, torques = self._guess(start, switch, sign)
                excess = self._excess(states)
                if best is None or excess < best[0]:
                    best = (excess, states, torques)
        guess_excess, states, torques = best
        result, converged = Plan(torques, states, guess_excess, self.hold), False
        n = self.steps
        # Two starting points for IPOPT: all states and torques zero (which converges best: a falling guess
        # can trap it in a poor local optimum), then, only if that did not converge, the best simulated
        # guess. The best plan wins.
        for guess in (np.r_[np.zeros(5 * n + 4), 1.0], np.r_[states.ravel(), torques, max(guess_excess, 0.0) + 1e-2]):
            if result.feasible or converged:
                break
            solution = np.array(self._solver(x0=guess, p=start, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg,
                                             ubg=self._ubg)["x"]).ravel()
            converged = bool(self._solver.stats().get("success", False))
            planned_states = solution[:4 * (n + 1)].reshape(n + 1, 4)
            # Measured on the solver's own states (played open loop, the unstable model would drift from
            # them; the env checks the plan with feedback instead, in certify).
            excess = self._excess(planned_states)
            if excess < result.excess:
                result = Plan(solution[4 * (n + 1):4 * (n + 1) + n], planned_states, excess, self.hold)
        return result


# Checking plans in the env -------------------------------------------------------------------------------

class PlanTracker:
    """A batched policy that follows one plan per env with LQR feedback around it, then balances with LQR.

    At each planning step (every ``hold`` env steps) the torque is the plan's plus
    LQR's correction for the deviation from the planned state, held for ``hold``
    steps; after the plan, plain LQR. Feedback is needed: the upright is unstable
    (e^(5.2·4) ~ 1e9 over a 4 s plan), so played open loop even the float32
    rounding of the actions would topple it.
    """

    def __init__(self, task: SegwayTask, plans: list[Plan]):
        self.task, self.plans = task, plans
        self.gain = lqr_design(task).gain
        self.hold = plans[0].hold if plans else 1
        self.length = max((len(p.torques) for p in plans), default=0)
        self.torques = np.zeros((len(plans), self.length))
        self.states = np.zeros((len(plans), self.length + 1, 4))
        for i, plan in enumerate(plans):
            self.torques[i, :len(plan.torques)] = plan.torques
            self.states[i, :len(plan.states)] = plan.states
        self.reset(len(plans))

    def reset(self, num_envs: int) -> None:
        if num_envs != len(self.plans):
            raise ValueError(f"PlanTracker holds {len(self.plans)} plans, not {num_envs}")
        self.step, self.action = 0, np.zeros((num_envs, 1))

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        state = np.asarray(observation, dtype=np.float64)[:, :4]
        k, self.step = self.step, self.step + 1
        j = k // self.hold
        if j >= self.length:
            return np.clip(-state @ self.gain, -1.0, 1.0).reshape(-1, 1)
        if k % self.hold == 0:
            torque = self.torques[:, j] / self.task.params.max_torque
            self.action = np.clip(torque - (state - self.states[:, j]) @ self.gain, -1.0, 1.0).reshape(-1, 1)
        return self.action


def certify(task: SegwayTask, starts: np.ndarray, plans: list[Plan],
            max_steps: int = MAX_EPISODE_STEPS) -> np.ndarray:
    """Which plans the env itself confirms: each start's episode, run by :class:`PlanTracker`, succeeds."""
    from segway_gym.control.planar.evaluation import rollout

    if not plans:
        return np.zeros(0, dtype=bool)
    return rollout(PlanTracker(task, plans), task.env_kwargs(), np.asarray(starts), max_steps).success


# The limit over a grid -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class LimitMap:
    """The recovery limit over a grid (arrays of shape (len(tilt_rates), len(tilts))).

    ``recoverable``: proven by an episode in the env (LQR's own, or a plan's); ``by_lqr``: the starts
    LQR balances, which need no plan; ``planned``: where the planner found a plan that keeps every
    limit; ``excess`` (rad): the best plan's, NaN where none was sought. ``checked``: the starts LQR
    balances next to its edge, where the planner was also run as a check on it (it should find a plan
    for each: their answer is known); ``planned`` says what it found there.
    """

    tilts: np.ndarray
    tilt_rates: np.ndarray
    recoverable: np.ndarray
    by_lqr: np.ndarray
    planned: np.ndarray
    excess: np.ndarray
    checked: np.ndarray
    key: str

    @property
    def fraction(self) -> float:
        return float(self.recoverable.mean())

    @property
    def agreement(self) -> float:
        """The fraction of the checked starts (known recoverable) that the planner found a plan for."""
        return float(self.planned[self.checked].mean()) if self.checked.any() else float("nan")

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **{name: getattr(self, name) for name in FIELDS[:-1]}, key=np.array(self.key))

    @classmethod
    def load(cls, path: Path) -> LimitMap:
        with np.load(path, allow_pickle=False) as data:
            return cls(*(data[name] for name in FIELDS[:-1]), str(data["key"]))


FIELDS = ("tilts", "tilt_rates", "recoverable", "by_lqr", "planned", "excess", "checked", "key")


def limit_key(task: SegwayTask, tilts: np.ndarray, tilt_rates: np.ndarray) -> str:
    """What a limit depends on: the machine, dt, substeps, the limits and the grid (a hash)."""
    facts = {"params": task.params.as_dict(), "dt": task.dt, "substeps": task.substeps,
             "tilt_limit": task.tilt_limit, "track_limit": task.track_limit,
             "tilts": [round(float(v), 12) for v in tilts], "tilt_rates": [round(float(v), 12) for v in tilt_rates]}
    return hashlib.sha256(json.dumps(facts, sort_keys=True).encode()).hexdigest()[:16]


def _edge(mask: np.ndarray) -> np.ndarray:
    """The cells of ``mask`` with a 4-neighbour outside it (or on the grid's border)."""
    padded = np.pad(mask, 1, constant_values=False)
    inner = padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    return mask & ~inner


def recovery_limit(task: SegwayTask, tilts: np.ndarray, tilt_rates: np.ndarray, planner: RecoveryPlanner | None
                   = None, progress=None, check_lqr_edge: bool = True) -> LimitMap:
    """The limit over a grid (see the module): LQR's episodes prove the starts it balances; from each other
    start the planner seeks a plan, and the env confirms the plans it finds.

    With ``check_lqr_edge``, the planner also runs from the starts LQR balances next to the edge of its
    region, whose answer is known, as a check on the planner (:attr:`LimitMap.agreement`). The machine
    is mirror-symmetric, so on a grid symmetric about 0 each start's mirror image gets the mirrored
    plan instead of a solve of its own; both are checked in the env. ``progress(n)`` is called per start.
    """
    from segway_gym.control.planar.controllers import lqr
    from segway_gym.control.planar.evaluation import region_of_attraction

    if not task.nominal:
        raise ValueError("recovery_limit: the limit is defined for the perfect machine (a nominal task)")
    planner = RecoveryPlanner(task) if planner is None else planner
    tilts, tilt_rates = np.asarray(tilts, dtype=np.float64), np.asarray(tilt_rates, dtype=np.float64)
    rows, cols = len(tilt_rates), len(tilts)
    by_lqr = region_of_attraction(lqr(task), task.env_kwargs(), tilts, tilt_rates)
    checked = _edge(by_lqr) if check_lqr_edge else np.zeros_like(by_lqr)
    wanted = ~by_lqr | checked
    symmetric = np.allclose(tilts, -tilts[::-1]) and np.allclose(tilt_rates, -tilt_rates[::-1])
    plans: dict[tuple[int, int], Plan] = {}
    for i, j in zip(*np.nonzero(wanted), strict=True):
        mirror = (rows - 1 - i, cols - 1 - j)
        if symmetric and mirror in plans:
            p = plans[mirror]
            plans[i, j] = Plan(-p.torques, -p.states, p.excess, p.hold)
        else:
            plans[i, j] = planner.plan((0.0, tilts[j], 0.0, tilt_rates[i]))
        if progress is not None:
            progress(1)
    excess = np.full((rows, cols), np.nan)
    for (i, j), plan in plans.items():
        excess[i, j] = plan.excess
    planned = excess <= 0.0  # NaN compares False
    cells = [cell for cell, plan in plans.items() if plan.feasible and not by_lqr[cell]]
    starts = np.array([(0.0, tilts[j], 0.0, tilt_rates[i]) for i, j in cells]).reshape(-1, 4)
    recoverable = by_lqr.copy()
    for cell, ok in zip(cells, certify(task, starts, [plans[c] for c in cells]), strict=True):
        recoverable[cell] = ok
    return LimitMap(tilts, tilt_rates, recoverable, by_lqr, planned, excess, checked,
                    limit_key(task, tilts, tilt_rates))


def fraction_of_limit(covered: np.ndarray, recoverable: np.ndarray) -> float:
    """The share of the limit's recoverable starts that a map (bool, same shape) covers."""
    return float((covered & recoverable).sum() / max(int(recoverable.sum()), 1))


def packaged_limit(task: SegwayTask, tilts: np.ndarray, tilt_rates: np.ndarray) -> LimitMap | None:
    """The shipped limit (``bench/roa_limit.py`` writes it) if it was computed for this task and grid."""
    if not task.nominal or not LIMIT_FILE.is_file():
        return None
    limit = LimitMap.load(LIMIT_FILE)
    return limit if limit.key == limit_key(task, tilts, tilt_rates) else None


class RegionOfAttraction:
    """train.py's ``eval_roa`` measurement: the share of evaluate.py's map
    (:func:`segway_gym.control.planar.evaluation.roa_axes`) that a policy balances to the time limit, beside
    LQR's and, where it is known, the physical limit's.

    It uses every ``stride``-th point of the map along each axis (441 of the 1681 starts for stride 2): a
    map is 1000 batched steps of the policy, which would otherwise cost more than the training between
    evaluations. The sub-grid's points are the map's own, so the packaged limit holds on it; evaluate.py
    measures the whole map.
    """

    def __init__(self, env_kwargs: dict, reference: Callable, stride: int = 2):
        from segway_gym.control.planar.evaluation import roa_axes

        self.env_kwargs = env_kwargs
        task = SegwayTask.from_kwargs(**env_kwargs)
        tilts, rates = roa_axes(task)
        limit = packaged_limit(task, tilts, rates)
        self.limit = None if limit is None else limit.recoverable[::stride, ::stride]
        self.tilts, self.rates = tilts[::stride], rates[::stride]
        self.lqr = float(self.covered(reference).mean())

    def covered(self, policy: Callable) -> np.ndarray:
        from segway_gym.control.planar.evaluation import region_of_attraction

        return region_of_attraction(policy, self.env_kwargs, self.tilts, self.rates)

    def measure(self, policy: Callable) -> dict[str, float]:
        covered = self.covered(policy)
        metrics = {"roa_fraction": float(covered.mean()), "roa_ratio_to_lqr": float(covered.mean()) / self.lqr}
        if self.limit is not None:
            metrics["roa_fraction_of_limit"] = fraction_of_limit(covered, self.limit)
        return metrics


__all__ = ["FIELDS", "LIMIT_FILE", "LimitMap", "Plan", "PlanTracker", "RecoveryPlanner", "RegionOfAttraction",
           "certify", "fraction_of_limit", "limit_key", "linear_bound", "packaged_limit", "recovery_limit"]
