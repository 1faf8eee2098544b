"""A steady-state Kalman filter for the Segway's sensors, and ``lqg``: LQR on what it estimates.

The filter estimates the mechanical state, the motor's torque (when it lags)
and the IMU's tilt bias from the noisy, quantised, biased readings that
:func:`segway_gym.sim.disturbances.sense` makes, on the linearised nominal
machine. Its model is what a task declares, nothing more:

* the state z = (x, phi, x_dot, phi_dot[, u], b): the four mechanical states,
  the applied torque u in action units if the motor lags (as in
  :func:`~segway_gym.control.planar.controllers.delayed_model`), and the tilt bias b;
* z' = A·z + B·c + w per step, where c is the command the motor receives this
  step (the controller knows it: it remembers what it commanded);
* the process noise w: the torque noise on each command (through B), pushes
  as a random force at the body's centre of gravity with their mean square
  (the share of time a push acts × E[F²]), a floor ``model_noise`` for all
  that the linear nominal model misses (another machine, large tilts), and a
  slow random walk of the bias (``bias_drift``), which keeps it estimated;
* the reading y = (x, phi + b, x_dot, phi_dot) + v, with v's variances the
  sensor's noise, plus the encoder's quantisation as uniform noise of
  variance step²/12 on x.

The gain is the steady state of the Kalman recursion (the discrete Riccati
equation), so it does not depend on the episode's age. The derivation and its
limits: ``docs/physics.md`` ("The Kalman filter").

>>> from segway_gym.envs.planar.task import SegwayTask
>>> design = kalman_design(SegwayTask.from_kwargs(obs_noise=[0, 0.003, 0.02, 0.02], tilt_bias=0.02))
>>> design.gain.shape, bool(np.all(np.abs(design.observer_eigenvalues) < 1))
((5, 4), True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from segway_gym.control.common import discretize
from segway_gym.control.planar.controllers import ActionsInFlight, DelayCompensatedLQR, delayed_model, lqr_design
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.sim import filtering, physics

MODEL_NOISE = 0.3
"""Default ``model_noise``: the std of an unmodelled torque per step, in action units (30% of the motor limit).
Large, since the filter's one machine is the nominal one and a task's may differ: chosen by a grid over
0.01-1 on seed 100 of the robustness suite (docs/physics.md, "The Kalman filter")."""
BIAS_DRIFT = 0.03
"""Default ``bias_drift``: the std of the bias's random walk, rad per √s (chosen with ``MODEL_NOISE``)."""
READING_FLOOR = 1e-4
"""The smallest std a reading is given (m, rad, m/s, rad/s), so that an exact one keeps the filter well posed."""


def check_residual_scale(scale) -> float:
    """``scale`` as a float if it is a residual policy's: a number in (0, 2] (action units per unit of the network's
    output; 2 lets a residual undo any action of lqg's), else a ValueError naming ``lqg_residual``."""
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (0 < scale <= 2):
        raise ValueError(f"lqg_residual must be a number in (0, 2] (the residual's share of the action range), "
                         f"got {scale!r}")
    return float(scale)


@dataclass(frozen=True)
class KalmanDesign:
    """What :func:`kalman_design` computed: the model, its noise and the steady-state gain."""

    a: np.ndarray  # (n, n): z' = a·z + b·c
    b: np.ndarray  # (n, 1), per unit of command (action units)
    c: np.ndarray  # (4, n): y = c·z + v
    process_covariance: np.ndarray  # (n, n): of w
    reading_covariance: np.ndarray  # (4, 4): of v
    gain: np.ndarray  # (n, 4): z+ = z- + gain·(y - c·z-)
    prior_covariance: np.ndarray  # (n, n): of z- in the steady state
    start_gain: np.ndarray  # (n, 4): z+ = start_gain·y at an episode's first reading, from the start's prior
    observer_eigenvalues: np.ndarray  # of (I - gain·c)·a, all inside the unit circle

    @property
    def size(self) -> int:
        return len(self.a)


def push_input(params, dt: float) -> np.ndarray:
    """(4,) change of the mechanical state over one step per newton of push held over it, about the upright."""
    segway = physics.model(params)
    per_newton = np.zeros((4, 1))
    per_newton[2:, 0] = physics.accelerations(0.0, 0.0, 0.0, segway, force=1.0)
    a, _ = physics.linearization(params)
    return discretize(a, per_newton, dt)[1][:, 0]


def push_mean_square(task: SegwayTask) -> float:
    """E[F²] per step of the task's pushes, N²: the share of time one acts times its magnitude's mean square."""
    pushes = task.pushes
    if not pushes.enabled:
        return 0.0
    low, high = pushes.push_force
    acting = pushes.duration_steps(task.dt) * task.dt
    share = pushes.push_rate * acting / (1.0 + pushes.push_rate * acting)  # mean idle time 1/rate, then a push
    return share * (low * low + low * high + high * high) / 3.0


def kalman_design(task: SegwayTask, model_noise: float = MODEL_NOISE, bias_drift: float = BIAS_DRIFT) -> KalmanDesign:
    """The steady-state Kalman filter for ``task``'s nominal machine, motor and sensor (module docstring)."""
    if not (np.isfinite(model_noise) and model_noise > 0):
        raise ValueError(f"model_noise must be a positive number (action units), got {model_noise!r}")
    if not (np.isfinite(bias_drift) and bias_drift > 0):
        raise ValueError(f"bias_drift must be a positive number (rad/√s), got {bias_drift!r}")
    design = lqr_design(task)
    motor_a, motor_b = delayed_model(design, task.actuator.motor_time_constant, 0, task.dt)
    n = len(motor_a) + 1  # and the bias, last
    a, b = np.eye(n), np.zeros((n, 1))
    a[:-1, :-1], b[:-1] = motor_a, motor_b
    c = np.zeros((4, n))
    c[:, :4] = np.eye(4)
    c[1, -1] = 1.0  # the IMU reads phi + b

    torque_variance = (task.actuator.torque_noise / task.params.max_torque) ** 2 + model_noise**2
    push = np.zeros(n)
    push[:4] = push_input(task.params, task.dt)
    bias = np.zeros(n)
    bias[-1] = 1.0
    process = (torque_variance * (b @ b.T) + push_mean_square(task) * np.outer(push, push)
               + bias_drift**2 * task.dt * np.outer(bias, bias))
    sensor = task.sensor
    variances = np.square(sensor.obs_noise)
    variances[0] += sensor.position_resolution**2 / 12.0  # rounding to the nearest count: uniform in ±step/2
    reading = np.diag(np.maximum(variances, READING_FLOOR**2))

    prior = scipy.linalg.solve_discrete_are(a.T, c.T, process, reading)
    gain = prior @ c.T @ np.linalg.inv(c @ prior @ c.T + reading)
    eigenvalues = np.linalg.eigvals((np.eye(n) - gain @ c) @ a)
    # The first reading meets the prior of a start instead: mean 0, each state uniform in ±reset_noise, the
    # motor at rest, the bias uniform in ±tilt_bias; the filter's first step from that prior (the estimate
    # is then the reading shrunk by how much more it scatters than the starts do).
    start = np.zeros(n)
    start[:4] = np.square(task.reset_noise) / 3.0
    start[-1] = sensor.tilt_bias**2 / 3.0
    start = np.diag(start)
    start_gain = start @ c.T @ np.linalg.inv(c @ start @ c.T + reading)
    return KalmanDesign(a, b, c, process, reading, gain, prior, start_gain, eigenvalues)


class SteadyStateKalman:
    """The filter of a :class:`KalmanDesign` over a batch of envs: ``update`` with each reading, ``predict``
    with each command. An episode's first reading is weighed against the prior of a start
    (``start_gain``), every later one with the steady-state gain; ``restart(mask)`` starts new episodes in
    some envs of the batch, ``reset(num_envs)`` in all."""

    def __init__(self, design: KalmanDesign):
        self.design = design
        self.reset(1)

    def reset(self, num_envs: int = 1) -> None:
        self.estimate = np.zeros((num_envs, self.design.size))
        self._first = np.ones(num_envs, dtype=bool)

    def restart(self, mask: np.ndarray) -> None:
        self.estimate[mask] = 0.0
        self._first[mask] = True

    def update(self, reading: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The estimate z+ given the (N, 4) readings of this step (of the envs ``rows`` selects, a mask; all by
        default; the others keep theirs)."""
        d = self.design
        estimate = filtering.update(self.estimate, reading, self._first, d.gain, d.start_gain, d.c)
        if rows is None:
            self.estimate, self._first = estimate, np.zeros_like(self._first)
        else:
            self.estimate = np.where(rows[:, None], estimate, self.estimate)
            self._first &= ~rows
        return self.estimate

    def predict(self, command: np.ndarray) -> None:
        """Advance the estimate one step under the (N,) commands the motors get during it."""
        self.estimate = filtering.predict(self.estimate, command, self.design.a, self.design.b)


class KalmanReadings:
    """The readings of a task's sensors replaced by what a steady-state Kalman filter (:func:`kalman_design`)
    estimates of the state, per env of a batch: the observation of a policy that acts through the filter
    instead of on the raw readings (train.py's ``observation_filter: kalman``, :class:`FilteredPolicy`).

    ``observe`` takes the (N, 4 + k) observations of a step and gives them back with their first four columns,
    the readings of x, phi, x_dot, phi_dot, replaced by the estimate of the true x, phi, x_dot, phi_dot (the
    bias taken out); the other columns (the actions in flight, a critic's state) are left as they are.
    ``act`` then tells it the actions commanded, so that the filter follows them through the motor's delay
    and lag, as ``lqg`` does.

    >>> from segway_gym.envs.planar.task import SegwayTask
    >>> readings = KalmanReadings(SegwayTask.from_kwargs(obs_noise=[0, 0.003, 0.02, 0.02], tilt_bias=0.02))
    >>> readings.reset(2)
    >>> readings.observe(np.array([[0.0, 0.05, 0.0, 0.1], [0.0, -0.05, 0.0, 0.0]])).shape
    (2, 4)
    >>> readings.act(np.array([0.1, -0.1]))
    """

    def __init__(self, task: SegwayTask, model_noise: float = MODEL_NOISE, bias_drift: float = BIAS_DRIFT,
                 residual_scale: float | None = None):
        self.filter = SteadyStateKalman(kalman_design(task, model_noise, bias_drift))
        self.in_flight = ActionsInFlight(task.actuator.action_delay)
        self.residual_scale = None if residual_scale is None else check_residual_scale(residual_scale)
        # lqg's gain (DelayCompensatedLQR's) on what it feeds back: the estimate less the bias, the actions in flight
        self.lqr_gain = None if residual_scale is None else DelayCompensatedLQR(task).gain
        self.reset(1)

    def reset(self, num_envs: int = 1) -> None:
        self.filter.reset(num_envs)
        self.in_flight.reset(num_envs)

    @property
    def num_envs(self) -> int:
        return len(self.filter.estimate)

    def restart(self, mask: np.ndarray) -> None:
        """New episodes in the envs where ``mask`` is true: their next reading is a start's."""
        self.filter.restart(mask)
        self.in_flight.restart(mask)

    def observe(self, observations: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The observations (N, 4 + k) with the readings replaced by the filter's estimate, after updating it
        with the readings of ``rows`` (a mask; all by default). Of the dtype given."""
        observations = np.asarray(observations)
        estimate = self.filter.update(observations[:, :4].astype(np.float64), rows)
        filtered = observations.copy()
        filtered[:, :4] = estimate[:, :4]
        return filtered

    def command(self, residuals: np.ndarray) -> np.ndarray:
        """The (N,) actions of a residual policy on ``lqg`` (``residual_scale`` set): lqg's action on the present
        estimate and actions in flight plus ``residual_scale`` times the (N,) or (N, 1) residuals, each clipped
        to [-1, 1] (lqg's own action is unclipped in the sum, so that zero residuals give exactly lqg's). Call it
        after :meth:`observe`, then :meth:`act` with what it gives."""
        if self.residual_scale is None:
            raise ValueError("command needs a residual_scale: these readings are not a residual policy's")
        residuals = np.clip(np.asarray(residuals, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)
        feedback = np.concatenate([self.filter.estimate[:, :-1], self.in_flight.values], axis=1)
        return np.clip(-(feedback @ self.lqr_gain) + self.residual_scale * residuals, -1.0, 1.0)

    def act(self, actions: np.ndarray) -> None:
        """Follow this step's (N,) or (N, 1) commanded actions (clipped to [-1, 1], as the env applies them)
        through the delay and the motor."""
        actions = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)
        self.filter.predict(self.in_flight.push(actions))


class FilteredPolicy:
    """A batch policy that acts on a Kalman filter's estimate (:class:`KalmanReadings`) instead of the raw
    readings: a model trained with ``observation_filter: kalman``.

    The filter is designed for a task's declared sensor, motor and nominal machine, as ``lqg``'s is, and like
    ``lqg`` the policy configures itself from the condition it runs on: the evaluations call
    ``for_task(env_kwargs)`` with each condition's settings (:func:`segway_gym.control.planar.evaluation.rollout`),
    which gives the same network behind that condition's filter. ``reset(num_envs)`` starts new episodes.

    With ``residual_scale`` (train.py's ``lqg_residual``) the network is a residual policy on ``lqg``: the action is
    lqg's on the same estimate plus ``residual_scale`` times the network's (:meth:`KalmanReadings.command`), so
    that a network of zeros is ``lqg`` itself.

    >>> from segway_gym.control.planar.controllers import lqr
    >>> policy = FilteredPolicy(lqr(), {"tilt_bias": 0.05}).for_task({"tilt_bias": 0.1})
    >>> policy(np.array([0.0, 0.1, 0.0, 0.0], dtype=np.float32)).shape
    (1,)
    """

    def __init__(self, policy, env_kwargs: dict, model_noise: float = MODEL_NOISE, bias_drift: float = BIAS_DRIFT,
                 residual_scale: float | None = None):
        self.policy = policy
        self.env_kwargs = dict(env_kwargs)
        self.model_noise, self.bias_drift = model_noise, bias_drift
        self.readings = KalmanReadings(SegwayTask.from_kwargs(**self.env_kwargs), model_noise, bias_drift,
                                       residual_scale)
        self.residual_scale = self.readings.residual_scale

    def __getattr__(self, name):  # observation_size, metadata...: the network's
        if name == "policy":
            raise AttributeError(name)
        return getattr(self.policy, name)

    def for_task(self, env_kwargs: dict) -> FilteredPolicy:
        """The same network behind a filter designed for ``env_kwargs``'s task."""
        return FilteredPolicy(self.policy, env_kwargs, self.model_noise, self.bias_drift, self.residual_scale)

    def reset(self, num_envs: int = 1) -> None:
        self.readings.reset(num_envs)
        if hasattr(self.policy, "reset"):
            self.policy.reset(num_envs)

    def exported_filter(self) -> dict:
        """The filter as an exported policy carries it (``ExportedPolicy.from_layers``'s ``observation_filter``):
        its arrays, its delay, and what it was designed with."""
        design = self.readings.filter.design
        described = {"a": design.a, "b": design.b[:, 0], "c": design.c, "gain": design.gain,
                     "start_gain": design.start_gain, "action_delay": self.readings.in_flight.delay,
                     "model_noise": self.model_noise, "bias_drift": self.bias_drift}
        if self.residual_scale is not None:
            described.update(lqr_gain=self.readings.lqr_gain, residual_scale=self.residual_scale)
        return described

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if obs.ndim not in (1, 2) or obs.shape[-1] < 4:
            raise ValueError(f"observation must have shape (4 + k,) or (N, 4 + k), got {obs.shape}")
        batch = np.atleast_2d(obs)
        if len(batch) != self.readings.num_envs:
            self.reset(len(batch))
        action = np.asarray(self.policy(self.readings.observe(batch)), dtype=np.float32).reshape(len(batch), -1)
        if self.residual_scale is not None:
            action = self.readings.command(action).astype(np.float32)[:, None]
        self.readings.act(action)
        return action[0] if obs.ndim == 1 else action


class LQG(DelayCompensatedLQR):
    """LQR through the motor's lag and delay (:class:`DelayCompensatedLQR`'s gain) on the state that a
    steady-state Kalman filter (:func:`kalman_design`) estimates from the sensors: the separation principle's
    controller for the linearised nominal machine with the task's declared noise, bias, encoder and motor.

    Stateful like ``lqr_delay``: it remembers the actions in flight and filters each env of a batch on its own;
    ``reset(num_envs)`` starts new episodes.

    >>> from segway_gym.envs.planar.task import SegwayTask
    >>> policy = LQG(SegwayTask.from_kwargs(tilt_bias=0.1, obs_noise=[0, 0.003, 0.02, 0.02]))
    >>> policy(np.array([0.0, 0.1, 0.0, 0.0], dtype=np.float32)).shape
    (1,)
    """

    def __init__(self, task: SegwayTask, model_noise: float = MODEL_NOISE, bias_drift: float = BIAS_DRIFT):
        self.filter = SteadyStateKalman(kalman_design(task, model_noise, bias_drift))
        super().__init__(task)

    def reset(self, num_envs: int = 1) -> None:
        super().reset(num_envs)
        self.filter.reset(num_envs)

    def _plant_state(self, obs: np.ndarray) -> np.ndarray:
        return self.filter.update(obs)[:, :-1]  # all but the bias: the state the gain was designed on

    def _advance(self, command: np.ndarray) -> None:
        self.filter.predict(command)


def lqg(task: SegwayTask | None = None, model_noise: float = MODEL_NOISE, bias_drift: float = BIAS_DRIFT) -> LQG:
    """:class:`LQG` for ``task``'s nominal machine, motor and sensors."""
    return LQG(SegwayTask() if task is None else task, model_noise, bias_drift)
