"""Nonlinear model predictive control of the two-wheeled Segway: ``mpc`` on SegwayTurn-v0 and the path ids.

Each step it plans both wheels' actions over the next ``horizon`` intervals of ``hold`` env steps on the exact
two-wheeled model (:func:`segway_gym.sim.two_wheel.integrate` at the env's dt and substeps, the nominal
machine), in the machine's own frame at this step: the plan starts at (x, y, ψ) = 0 with the measured pitch,
speed, yaw rate and pitch rate. Its cost is the task's reward cost, without its cap:

* **riding** (``goal="ride"``): tilt, tilt rate, torque, and the speed and yaw-rate errors to the commands,
  held over the horizon;
* **a path** (``goal="path"``): tilt, tilt rate, torque, the speed error to the path speed, and the cross-track
  and heading errors of each planned pose to the path at the point a rider at the path speed would have
  reached by then. The path comes from the observation alone: the nearest point (from the cross-track and
  heading errors) and the ``lookahead`` points ahead, in the machine's frame, joined by straight lines,
  with the heading between them interpolated.

Both end on the cost-to-go of the two-wheeled LQR (:func:`~segway_gym.control.two_wheel.controllers.lqr_solution`)
on the error of (pitch, speed, yaw rate, pitch rate), riding to the commands or, on a path, to the path speed
and the yaw rate of its heading's bend at the horizon; the constraints are each wheel's motor limit, the tilt
limit, and on a path the path limit (``|cross-track|`` within it, in the tilt's units).

It solves as every family's MPC does (:mod:`segway_gym.control.planning`). It never hands over: on a path, its
LQR follows pure pursuit's commands, which the plan improves on everywhere, and a failed or late solve falls
back to that LQR's action for the step. A known action delay is compensated by prediction, as the planar
MPC does; the motor lag is not modelled; the sensor's noise and bias are taken as they come (the two-wheeled
family has no filter yet). The derivation and its limits: ``docs/physics.md``, "Model predictive control (``mpc``)".
"""

from __future__ import annotations

import functools
import math

import numpy as np

from segway_gym.control.common import ActionsInFlight
from segway_gym.control.planning import MPCSettings, RecedingHorizon, casadi, sqp_step
from segway_gym.control.two_wheel.controllers import TwoWheelLQR, lqr_solution, observation_batch
from segway_gym.envs.two_wheel.task import TwoWheelTask
from segway_gym.sim import two_wheel

DEFAULT_SETTINGS = MPCSettings(handover=False)
"""The two-wheeled MPC's settings where none are given: it plans every step."""


class TwoWheelMPC:
    """The two-wheeled Segway's nonlinear MPC (the module's docstring is its manual), as a batch policy.

    A (C,) observation gives a (2,) action, an (N, C) batch (N, 2), each row planned on its own. Stateful: each
    row's last plan and the actions in flight; ``reset(num_envs)`` starts new episodes.

    >>> policy = TwoWheelMPC(TwoWheelTask(goal="ride"), MPCSettings(horizon=10, handover=False))
    >>> action = policy(np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0], dtype=np.float32))  # ride ahead at 1 m/s
    >>> action.shape, bool(action[0] < 0 and action[1] < 0)  # first back, to lean forward
    ((2,), True)
    """

    def __init__(self, task: TwoWheelTask | None = None, settings: MPCSettings | None = None):
        self.task = task = TwoWheelTask() if task is None else task
        self.settings = settings = DEFAULT_SETTINGS if settings is None else settings
        if not isinstance(settings, MPCSettings):
            raise ValueError(f"settings must be an MPCSettings, got {settings!r}")
        if settings.model != "nonlinear":
            raise ValueError("the two-wheeled mpc predicts with the nonlinear model only: model must be 'nonlinear'")
        self.lqr = TwoWheelLQR(task)
        self.gain, self.terminal_cost = lqr_solution(task)
        self.machine = two_wheel.model(task.params.replace(wheel_radius_difference=0.0))
        self.delay = task.action_delay
        self.observation_size = task.observation_space().shape[0]
        self.path = task.goal == "path"
        if self.path:
            # The arc lengths of the observed points: the nearest point, then each lookahead point (whole path points).
            self.knots = np.r_[0.0, task.path.lookahead_steps * task.path.path_spacing]
        self._build()
        self.reset(1)

    def _build(self) -> None:
        ca = casadi()
        task, settings = self.task, self.settings
        n, hold, weights = settings.horizon, settings.hold, task.weights
        state, action = ca.SX.sym("s", 7), ca.SX.sym("a", 2)
        after = tuple(state[i] for i in range(7))
        for _ in range(hold):
            after = two_wheel.integrate(after, action[0] * task.params.max_torque, action[1] * task.params.max_torque,
                                        task.dt, task.substeps, self.machine, sin=ca.sin, cos=ca.cos)
        step = ca.Function("step", [state, action], [ca.vertcat(*after)])
        # Parameters: riding, (v_cmd, yaw_cmd); on a path, the path speed and the end's yaw rate, then the observed
        # path points' x, y and headings (one per knot), and the arc length at the plan's start.
        knots = len(self.knots) if self.path else 0
        parameter_size = 2 + (3 * knots + 1 if self.path else 0)
        root = math.sqrt
        torque = root(hold * 0.5 * weights.torque_weight)
        factor = ca.DM(np.linalg.cholesky(self.terminal_cost + 1e-12 * np.eye(4)).T)
        limit = task.tilt_limit - settings.tilt_margin

        def measure(states, actions, parameters):
            pitch, speed, yaw_rate, pitch_rate = states[3, :], states[4, :], states[5, :], states[6, :]
            speed_reference, yaw_rate_reference = parameters[0], parameters[1]
            # The terms of the LQR's states (pitch, speed, yaw rate, pitch rate) run over s_1..s_{N-1}: at s_N the
            # cost-to-go stands for them. A path's own terms run over every planned pose.
            lqr_terms = [root(hold * weights.tilt_weight) * pitch, root(hold * weights.tilt_rate_weight) * pitch_rate,
                         root(hold * weights.speed_weight) * (speed - speed_reference)]
            limited, path_terms = [pitch.T], []
            if self.path:
                # Each planned pose is measured against the path where the machine itself has got to along it: the
                # arc length it has ridden (its own predicted speed, integrated), not where a rider at the path
                # speed would be; the path between the observed points is the straight lines through them.
                ridden = parameters[2 + 3 * knots] + ca.cumsum(speed.T * (hold * task.dt)).T
                along = along_path(ridden, self.knots)  # (knots, n)
                x_reference = ca.mtimes(parameters[2:2 + knots].T, along)
                y_reference = ca.mtimes(parameters[2 + knots:2 + 2 * knots].T, along)
                heading_reference = ca.mtimes(parameters[2 + 2 * knots:2 + 3 * knots].T, along)
                # The cross-track error: the offset from the reference point across the path's heading there.
                cross = (states[1, :] - y_reference) * ca.cos(heading_reference) \
                    - (states[0, :] - x_reference) * ca.sin(heading_reference)
                path_terms = [root(hold * weights.cross_track_weight) * cross,
                              root(hold * weights.heading_weight) * (states[2, :] - heading_reference)]
                limited.append(task.tilt_limit / task.path_limit * cross.T)  # in the tilt's units
            else:
                lqr_terms.append(root(hold * weights.yaw_rate_weight) * (yaw_rate - yaw_rate_reference))
            stage = [term[:, :n - 1] for term in lqr_terms] + path_terms
            last = ca.vertcat(pitch[n - 1], speed[n - 1] - speed_reference, yaw_rate[n - 1] - yaw_rate_reference,
                              pitch_rate[n - 1])
            residual = ca.vertcat(*(ca.vec(term) for term in stage), torque * ca.vec(actions),
                                  ca.mtimes(factor, last))
            return residual, ca.vertcat(*limited)

        limits = np.full(n * (2 if self.path else 1), limit)
        self._horizon = RecedingHorizon(settings, sqp_step(step, n, parameter_size, measure, limits, settings),
                                        action_size=2)
        start, parameters = ca.MX.sym("start", 7), ca.MX.sym("p", parameter_size)
        # A fresh plan's first guess: the LQR's closed loop over the horizon, saturated at the motor limits, riding
        # to the commands (on a path: to the path speed and the yaw rate of the bend at the horizon's end).
        given = ca.SX.sym("p", parameters.numel())
        error = ca.vertcat(state[3], state[4] - given[0], state[5] - given[1], state[6])
        lqr_action = ca.fmin(1.0, ca.fmax(-1.0, -ca.mtimes(ca.DM(self.gain), error)))
        loop = ca.Function("loop", [state, given], [step(state, lqr_action), lqr_action])
        _, guessed = loop.mapaccum("loop_plan", n)(start, ca.repmat(parameters, 1, n))
        self._lqr_plan = ca.Function("lqr_plan", [start, parameters], [guessed]).expand()

    @property
    def stats(self):
        """What it did since the last reset (:class:`~segway_gym.control.planning.SolveStats`)."""
        return self._horizon.stats

    def reset(self, num_envs: int = 1) -> None:
        """Start new episodes in a batch of ``num_envs``: no plans, nothing in flight, the counts cleared."""
        self._horizon.reset(num_envs)
        self._in_flight = ActionsInFlight(self.delay, num_envs, action_size=2)

    def __call__(self, observation) -> np.ndarray:
        obs, batch = observation_batch(observation, self.observation_size)
        if len(batch) != len(self._horizon.plans):
            self.reset(len(batch))
        fallback = np.asarray(self.lqr(batch), dtype=np.float64)
        starts = self._predicted(batch)
        actions = np.empty((len(batch), 2))
        for row in range(len(batch)):
            parameters = self._parameters(batch[row], starts[row])
            guess = functools.partial(self._lqr_plan, starts[row], parameters)
            actions[row] = self._horizon.act(row, starts[row], parameters, fallback[row], guess)
        self._in_flight.push(actions)
        actions = actions.astype(np.float32)
        return actions[0] if obs.ndim == 1 else actions

    def _predicted(self, batch: np.ndarray) -> np.ndarray:
        """The (N, 7) states in this step's machine frame when its actions take effect: the measured pitch, speed,
        yaw rate and pitch rate at the origin, moved through the actions in flight on the nominal model."""
        count = len(batch)
        moved = (np.zeros(count), np.zeros(count), np.zeros(count), batch[:, 0], batch[:, 2], batch[:, 3], batch[:, 1])
        torque = self.task.params.max_torque
        for column in range(self.delay - 1, -1, -1):  # the oldest in flight first
            left, right = self._in_flight.values[:, column, 0], self._in_flight.values[:, column, 1]
            moved = two_wheel.integrate(moved, left * torque, right * torque, self.task.dt, self.task.substeps,
                                        self.machine, sin=np.sin, cos=np.cos)
        return np.stack(moved, axis=1)

    def _parameters(self, observation: np.ndarray, start: np.ndarray) -> np.ndarray:
        """The plan's parameters for one observation and its predicted start (see :meth:`_build`)."""
        if not self.path:
            return observation[4:6].copy()
        points = self.reference_points(observation)
        headings = self.reference_headings(observation, points)
        # The start's arc length: how far along the path's heading at the nearest point it lies beyond that point.
        offset = start[:2] - points[0]
        ridden = float(offset @ (math.cos(headings[0]), math.sin(headings[0])))
        # The yaw rate of the path's bend where a rider at the path speed ends the plan: the speed times the
        # heading's rate of turn there.
        speed = self.task.path.path_speed
        end = ridden + speed * self.settings.horizon_seconds(self.task.dt)
        bends = np.diff(headings) / np.diff(self.knots)
        segment = min(int(np.searchsorted(self.knots, end, side="right")) - 1, len(bends) - 1)
        bend = bends[segment] if len(bends) else 0.0
        return np.concatenate([[speed, speed * bend], points[:, 0], points[:, 1], headings, [ridden]])

    def reference_points(self, observation: np.ndarray) -> np.ndarray:
        """The (1 + lookahead, 2) path points the observation shows, in the machine's frame: the nearest one, then
        the lookahead points. The nearest lies across the path from the machine: cross-track c to the right of
        the path's heading -heading_error, so at (c·sin ψ_p, -c·cos ψ_p) with ψ_p = -heading_error."""
        cross, path_heading = observation[4], -observation[5]
        nearest = (cross * math.sin(path_heading), -cross * math.cos(path_heading))
        ahead = observation[6:6 + 2 * (len(self.knots) - 1)].reshape(-1, 2)
        return np.vstack([nearest, ahead])

    @staticmethod
    def reference_headings(observation: np.ndarray, points: np.ndarray) -> np.ndarray:
        """The path's heading at each of ``points``: the observed one at the nearest, then the direction of the
        chord from the point before to the point after (to the point itself at the last), unwrapped."""
        headings = [-observation[5]]
        for index in range(1, len(points)):
            after = points[min(index + 1, len(points) - 1)]
            before = points[index - 1]
            delta = after - before
            headings.append(math.atan2(delta[1], delta[0]))
        return np.unwrap(np.array(headings))


def along_path(arc, knots: np.ndarray):
    """The weights (len(knots), n) that interpolate a polyline's values linearly at the (1, n) arc lengths ``arc``
    (CasADi), between the fixed ``knots`` (increasing), held at the ends: each knot's hat function."""
    ca = casadi()
    clamped = ca.fmin(ca.fmax(arc, float(knots[0])), float(knots[-1]))
    rows = []
    for index, knot in enumerate(knots):
        rising = (clamped - knots[index - 1]) / (knot - knots[index - 1]) if index > 0 else None
        falling = (knots[index + 1] - clamped) / (knots[index + 1] - knot) if index < len(knots) - 1 else None
        if rising is None:
            hat = falling
        elif falling is None:
            hat = rising
        else:
            hat = ca.fmin(rising, falling)
        rows.append(ca.fmax(0.0, ca.fmin(1.0, hat)))
    return ca.vertcat(*rows)


def two_wheel_mpc(task: TwoWheelTask | None = None, settings: MPCSettings | None = None) -> TwoWheelMPC:
    """``mpc`` for ``task``'s nominal machine (:class:`TwoWheelMPC`)."""
    return TwoWheelMPC(TwoWheelTask() if task is None else task, settings)


__all__ = ["DEFAULT_SETTINGS", "TwoWheelMPC", "along_path", "two_wheel_mpc"]
