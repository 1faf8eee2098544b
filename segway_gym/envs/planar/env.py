"""Segway-v0: a wheeled inverted pendulum, balanced by a wheel motor."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from segway_gym.envs.core import commands
from segway_gym.envs.core.actions import validate_single
from segway_gym.envs.core.base import SimulatedEnv
from segway_gym.envs.core.contract import (
    OBSERVATION_BOUND,
    PARAMS_INFO,
    in_bounds,
    on_floats,
)
from segway_gym.envs.planar.step import COST, ENERGY, REWARD, actuate, held, lagged, outcome, step_info
from segway_gym.envs.planar.task import SegwayTask, is_terminal
from segway_gym.envs.registration import DEFAULT_ENV_ID
from segway_gym.sim import disturbances, physics


class SegwayEnv(SimulatedEnv):
    """
    ## Description

    A Segway: a body (chassis and rider) pivots on the axle of a wheel that rolls
    without slipping along a straight track. A motor between body and wheel turns
    the wheel and, in reaction, the body the other way. The upright is unstable;
    the goal is to keep the body up and the machine near the origin. The physics
    is the planar Lagrange model ``q_ddot = M(q)^-1 f(q, q_dot, u)`` (eq. 1.28),
    integrated with classic RK4; the model, its symbols and every force added to
    it are explained in the project's physics page, ``docs/physics.md``, and the
    formulas live in :mod:`segway_gym.sim.physics` as pure functions.

    ``Segway-v0`` is the perfect machine: known parameters, exact state, instant
    torque, no disturbance. ``SegwayRobust-v0`` is the same task on an uncertain,
    noisy, slow and pushed machine (the disturbance arguments below, with
    realistic defaults; ``segway_gym.ROBUST_DEFAULTS``).

    Two tasks ride it instead of parking it (the command arguments below):

    * ``SegwayVelocity-v0`` (``segway_gym.VELOCITY_DEFAULTS``): a rider asks for a
      wheel speed v_cmd, uniform in ±1.5 m/s and changed every 2-4 s; reach it
      and hold it, upright, on an open path (track_limit 1e6 m). The position
      does not count (position_weight 0) and the speed error counts ten times
      more than in Segway-v0 (velocity_weight 1.0).
    * ``SegwayGoto-v0`` (``segway_gym.GOTO_DEFAULTS``): a target x_target uniform in
      ±2 m on the 3 m track, one per episode (shorter ``command_hold`` moves it
      mid-episode); go there and stop, upright (position_weight 0.25).

    A constant speed upright, and rest at any x, are equilibria of the model with
    zero torque (it has no rolling resistance), so the LQR baseline tracks both by
    regulating the error to the command.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the motor torque command as a fraction of
    ``params.max_torque``, so ``u = a * max_torque`` (N·m). Positive torque
    drives the wheel towards +x and pushes the body back towards -phi. Actions
    outside [-1, 1] are clipped; NaN, inf, strings and booleans raise
    ``ValueError`` and leave the state untouched.

    ## Observation Space

    ``Box(float32, (4 + observe_actions,))``: what the sensors read of the state
    (the state itself on the perfect machine), then the last actions:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | wheel position x | -float32 max | float32 max | m |
    | 1 | body tilt phi from the upright (+ leans towards +x) | -float32 max | float32 max | rad |
    | 2 | wheel velocity x_dot | -float32 max | float32 max | m/s |
    | 3 | tilt rate phi_dot | -float32 max | float32 max | rad/s |
    | 4 | the command (tracking tasks only): v_cmd or x_target | command_range[0] | command_range[1] | m/s or m |
    | 4 + c + j | the action of j steps ago (``observe_actions`` of them; c = 1 with a command) | -1 | 1 | |

    The command shown is the one in force for the next step.

    No state is out of bounds, so every observation, the one that ends an
    episode included, lies inside the space. (Should the simulation diverge,
    which only an extreme machine or dt can make it do, the episode ends and
    the observation is the state clipped into the space, NaN read as 0.)

    ## Rewards

    ``reward = alive_bonus - min(cost, max_cost)`` with the quadratic cost
    ``tilt_weight·phi² + tilt_rate_weight·phi_dot² + position_weight·(x - x_ref)²
    + velocity_weight·(x_dot - v_ref)² + torque_weight·a²`` on the true state after the
    step and the clipped action a. The references are 0 (the origin, at rest),
    except that a tracking task's command in force during the step is x_ref
    (``"position"``) or v_ref (``"velocity"``). The cost is what LQR minimises, so RL agents and
    the LQR baseline (:mod:`segway_gym.control.planar.controllers`) are scored on one scale.
    With the defaults every step's reward lies in [0, 1]; a 1000-step episode
    that never tilts scores close to 1000.

    ``info`` holds the five cost terms (``cost_tilt``, ``cost_tilt_rate``,
    ``cost_position``, ``cost_velocity``, ``cost_torque``), their sum ``cost``,
    the applied ``torque`` in N·m (at the end of the step) and the mechanical
    ``energy`` T + U in J; with pushes, ``push_force`` (N) of the step; with a
    command, ``command``, the one the step was scored against; with machine
    randomisation, the reset's info holds the episode's ``params`` (a dict).

    ## Starting State

    Each of x, phi, x_dot, phi_dot is drawn uniformly from ±reset_noise (units
    as above; default ±0.1) through ``self.np_random``, as is everything random
    about an episode (its machine, bias, noise, pushes and commands), so the
    same seed gives the same episode.
    ``reset(options={"state": [x, phi, x_dot, phi_dot]})`` starts from an exact
    state instead (four finite numbers with |x| <= track_limit,
    |phi| <= tilt_limit and rates of at most 100 m/s and rad/s, else ``ValueError``).

    ## Episode End

    * Termination: |phi| > tilt_limit (the body falls; default 0.5 rad, 29°) or
      |x| > track_limit (the Segway leaves the track; default 3 m), on the true state.
    * Truncation: ``gym.make`` adds ``TimeLimit`` at 1000 steps (10 s at the default dt).

    ## Arguments

    >>> import gymnasium as gym
    >>> import segway_gym
    >>> env = gym.make("Segway-v0", dt=0.01, tilt_weight=10.0)
    >>> env.observation_space.shape, env.action_space.shape
    ((4,), (1,))
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> 0.0 <= reward <= 1.0 and not terminated
    True

    The task (:class:`~segway_gym.envs.planar.task.SegwayTask` holds the defaults):

    * ``params``: :class:`~segway_gym.sim.params.SegwayParams` or a dict of its
      fields; the (nominal) machine (default: a full-size Segway with rider).
    * ``dt``: seconds per ``step``, in [1e-5, 1] (default 0.01); the action is held for dt.
    * ``substeps``: RK4 steps per ``step`` (default 1).
    * ``alive_bonus`` (1.0), ``tilt_weight`` (10.0), ``tilt_rate_weight`` (0.1),
      ``position_weight`` (0.1), ``velocity_weight`` (0.1), ``torque_weight``
      (0.1), ``max_cost`` (1.0): the reward, see Rewards and
      :class:`~segway_gym.envs.planar.reward.RewardWeights`.
    * ``tilt_limit``: rad, |phi| beyond it terminates (default 0.5; at most pi).
    * ``track_limit``: m, |x| beyond it terminates (default 3.0).
    * ``reset_noise``: one bound for all four state variables or four bounds
      (default 0.1); the start is uniform in ±reset_noise.
    * ``observe_actions``: append the last k actions (most recent first) to the
      observation (default 0), which an agent needs to act through a delay.

    The disturbances, all off by default (:mod:`segway_gym.sim.disturbances`):

    * ``param_ranges``: ``{field: [low, high]}``; each episode's machine has
      these ``SegwayParams`` fields drawn uniformly (a rider of 50-120 kg on a
      35 kg chassis: ``{"body_mass": [85, 155]}``).
    * ``obs_noise``: standard deviation of Gaussian noise on each observed
      state component, one number or four (m, rad, m/s, rad/s; default 0).
    * ``tilt_bias``: rad; each episode's constant IMU offset on phi is uniform in ±tilt_bias.
    * ``position_resolution``: m; x is read as a wheel encoder would, in
      multiples of it (default 0: exact).
    * ``motor_time_constant``: s; the applied torque follows its command as a
      first-order lag, integrated with the mechanics (default 0: at once).
    * ``action_delay``: control steps between an action and the torque it
      commands (default 0).
    * ``torque_noise``: N·m; standard deviation of Gaussian noise on each
      step's torque command (default 0).
    * ``push_rate``: pushes per second (a Poisson process while none acts;
      default 0), each a horizontal force on the body at its centre of gravity,
      of magnitude uniform in ``push_force`` (N, default [50, 150]), random
      direction, lasting ``push_duration`` (s, default 0.2).

    The command of a tracking task, off by default (:mod:`segway_gym.envs.core.commands`):

    * ``command``: ``"none"`` (default), ``"velocity"`` or ``"position"``.
    * ``command_range``: [low, high] of each commanded speed (m/s) or target (m,
      inside ±track_limit); default [-1, 1].
    * ``command_hold``: s, [low, high] of how long each command holds (default [2, 4]).
    * ``command_ramp``: the reference moves to each new command at this rate
      (m/s² or m/s) instead of jumping (default 0: it jumps).
    * ``command_horizon``: s the drawn commands last, then the last holds (default: the
      whole registered episode, 1000 steps of dt: 10 s at the default dt).

    And ``render_mode``: None, ``"human"`` (a pygame window) or ``"rgb_array"``
    (HxWx3 uint8 frames). Rendering needs ``pip install "segway-gym[render]"``.

    Every argument is validated; a bad value raises ``ValueError`` naming it,
    an unknown name ``TypeError``.

    ## Version History

    * v0: Initial version: eq. 1.28 with RK4, the default machine of
      :class:`~segway_gym.sim.params.SegwayParams`, the bounded LQR-shaped reward.
      Since segway-gym 0.2: the disturbance arguments (all off by default, so
      the default MDP is unchanged), and the observation bounds of x and phi
      widened from twice the termination limits to the float32 range (a
      terminal observation could lie outside the old bounds). Since segway-gym 0.3: the
      command arguments (off by default) and the ids ``SegwayVelocity-v0`` and
      ``SegwayGoto-v0``.
    """

    _task_class = SegwayTask
    _default_id = DEFAULT_ENV_ID

    def __init__(self, render_mode: str | None = None, **task_kwargs: Any):
        super().__init__(render_mode, task_kwargs)
        task = self.task
        # Cached for the hot path: locals beat attribute chains in step().
        self._nominal = task.nominal
        self._weights = task.weights
        self._tilt_limit = task.tilt_limit
        self._track_limit = task.track_limit
        self._dt = task.dt
        self._substeps = task.substeps
        self._segway = physics.model(self._params)  # its coefficients of eq. 1.28
        self._max_torque = self._params.max_torque
        self._reports_push = task.pushes.enabled
        self._move = lagged if task.actuator.motor_time_constant > 0 else held
        self._noisy_components = task.sensor.noisy_components
        self._command_kind = task.commands.kind
        self._max_command_change = task.commands.max_change(task.dt)

        self._torque = 0.0  # the applied torque (N·m): the motor lag's state
        self._history = [0.0] * task.history_length  # the last actions, most recent first
        self._tilt_bias = 0.0
        self._push = (0, 0, 0.0)  # the current or next push: start step, end step, force (N)
        self._force = 0.0  # this step's push
        self._schedule: tuple[np.ndarray, np.ndarray] | None = None  # the command's (starts, levels)
        self._reference = 0.0  # the command in force: m/s or m

    def set_sensor(self, obs_noise=None, tilt_bias=None) -> None:
        """Change the sensor noise levels or the tilt bias range from the next step (noise) or episode
        (bias) on: a curriculum's step (:meth:`SegwayTask.with_sensor` says what may change)."""
        self.task = self.task.with_sensor(obs_noise, tilt_bias)

    # Gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        start = self._reset_start(seed, options)
        # The same draws, in the same order, as a batch of one (SegwayVectorEnv).
        episode = self.task.sample_episodes(self.np_random, 1, start)
        self._state = tuple(float(v) for v in episode.start[0])
        if episode.machine is not None:
            self._params = self.task.machine.machine(self.task.params, episode.machine[:, 0])
            self._segway = physics.model(self._params)
            self._max_torque = self._params.max_torque
        if episode.tilt_bias is not None:
            self._tilt_bias = float(episode.tilt_bias[0])
        if episode.push is not None:
            self._push = tuple(v[0].item() for v in episode.push)
        if episode.command is not None:
            self._schedule = episode.command[0][:, 0], episode.command[1][:, 0]
            self._reference = float(self._schedule[1][0])
        self._torque = self._force = 0.0
        self._history = [0.0] * len(self._history)
        self._elapsed_steps = 0
        if self.render_mode == "human":
            self.render()
        # The start's cost terms, with no torque yet, so info has the same keys at reset and step.
        earned = self._outcome(self._state, 0.0)
        obs = self._observation(False) if not self._nominal else np.array(self._state, dtype=np.float32)
        info = self._info(earned, self._reference)
        if episode.machine is not None:
            info[PARAMS_INFO] = self._params.as_dict()
        return obs, info

    def step(self, action):
        self._require_reset("step")
        a = validate_single(action)  # validates before anything changes
        if self._nominal:  # the sequence with every model off: the action's torque, applied at once
            x, phi, x_dot, phi_dot, torque = on_floats(
                held, (self._state, 0.0, a * self._max_torque, 0.0, self._dt, self._substeps, self._segway),
                (math.sin, math.cos, 0.0), (np.sin, np.cos, 0.0))
        else:
            x, phi, x_dot, phi_dot, torque = self._disturbed_step(a)
        self._state = state = (x, phi, x_dot, phi_dot)
        self._torque = torque
        self._elapsed_steps += 1

        earned = self._outcome(state, a)  # the five cost terms, the cost, the reward, the energy
        terminated = is_terminal(x, phi, self._tilt_limit, self._track_limit)
        info_command = self._reference
        if self._schedule is not None:  # the command of the next step, which the observation shows
            self._reference = commands.next_reference(self._reference, self._elapsed_steps, self._schedule,
                                                      self._max_command_change)
        if self._nominal:
            obs = np.array(state, dtype=np.float32) if not terminated else self._terminal_observation(state)
        else:
            obs = self._observation(terminated)
        info = self._info(earned, info_command)
        if terminated and not math.isfinite(earned[ENERGY]):
            self._warn_diverged_once()
        if self.render_mode == "human":
            self.render()
        return obs, earned[REWARD], terminated, False, info

    # The disturbed machine ------------------------------------------------------------
    def _disturbed_step(self, a: float):
        """The step sequence (:mod:`segway_gym.envs.planar.step`) with the models that are on, with the same functions
        and draws as the batch: ``(x, phi, x_dot, phi_dot, torque)`` after it."""
        task, rng = self.task, self.np_random
        actuator = task.actuator
        history = self._history
        history.insert(0, a)
        history.pop()
        noise = rng.standard_normal() if actuator.torque_noise > 0 else 0.0
        start, end, push = self._push
        self._force = force = disturbances.push_at(self._elapsed_steps, start, end, push)
        commanded = history[actuator.action_delay]
        moved = on_floats(actuate, (self._state, self._torque, commanded, self._max_torque, noise,
                                    actuator.torque_noise, force, actuator.motor_time_constant, self._dt,
                                    self._substeps, self._segway, self._move),
                          (math.sin, math.cos, min, max), (np.sin, np.cos, np.minimum, np.maximum))
        if task.pushes.enabled and self._elapsed_steps + 1 == end:
            self._push = tuple(v[0].item() for v in task.pushes.schedule(rng, np.array([end]), self._dt))
        return moved

    def _observation(self, terminated: bool) -> np.ndarray:
        """What the sensors read of the true state, then the last actions."""
        sensor = self.task.sensor
        reading = self._state
        if sensor.enabled:
            noise = [0.0, 0.0, 0.0, 0.0]
            if sensor.noisy:  # only the components that have noise are drawn, as in the batch
                draws = self.np_random.standard_normal(len(self._noisy_components))
                for k, draw in zip(self._noisy_components, draws, strict=True):
                    noise[k] = draw
            reading = disturbances.sense(reading, self._tilt_bias, noise, sensor.obs_noise,
                                         sensor.position_resolution)
        if terminated:
            reading = [in_bounds(float(v), OBSERVATION_BOUND) for v in reading]
        shown = [self._reference] if self._schedule is not None else []
        return np.array([*reading, *shown, *self._history[:self.task.observe_actions]], dtype=np.float32)

    def _outcome(self, state, a: float):
        """:func:`segway_gym.envs.planar.step.outcome` of ``state`` and the action ``a`` against this step's command."""
        x_ref, v_ref = commands.cost_references(self._command_kind, self._reference)
        return on_floats(outcome, (state, a, self._weights, x_ref, v_ref, self._segway), (math.cos, min), (np.cos, min))

    @staticmethod
    def _terminal_observation(state) -> np.ndarray:
        return np.array([in_bounds(v, OBSERVATION_BOUND) for v in state], dtype=np.float32)

    def _info(self, earned, command: float) -> dict[str, float]:
        info = step_info(earned, earned[COST], self._torque, earned[ENERGY])
        if self._reports_push:
            info["push_force"] = self._force
        if self._schedule is not None:
            info["command"] = command
        return info

    def _new_renderer(self):
        from segway_gym.envs.planar.rendering import SegwayRenderer

        return SegwayRenderer(self.task.params, self._track_limit, self.metadata["render_fps"], caption=self._env_id())

    def _draw(self, renderer) -> None:
        renderer.draw(self._state, self._torque, self._elapsed_steps * self.task.dt, push_force=self._force,
                      command=self._reference if self._schedule is not None else None,
                      command_kind=self._command_kind)
