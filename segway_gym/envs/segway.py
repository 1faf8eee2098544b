"""Segway-v0: a wheeled inverted pendulum, balanced by a wheel motor."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from segway_gym.envs.reward import cost_terms, reward_from_cost
from segway_gym.envs.task import SegwayTask, check_render_mode, is_terminal
from segway_gym.sim import physics
from segway_gym.sim.params import SegwayParams


def action_to_float(action) -> float:
    """The single action value as a float, clipped to [-1, 1]; ValueError if NaN or inf."""
    # Fast path for what SB3 and most users send: a float32 array of shape (1,).
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":
        value = action.item()  # a Python float, without the numpy scalar that action[0] builds
    else:
        try:
            array = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"action must be a number or an array of shape (1,), got {action!r}") from error
        if array.size != 1 or array.ndim > 1:
            raise ValueError(f"action must have shape (1,), got shape {array.shape}")
        value = float(array.reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"action must be finite, got {action!r}")
    return -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)


class SegwayEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    A Segway: a body (chassis and rider) pivots on the axle of a wheel that rolls
    without slipping along a straight track. A motor between body and wheel turns
    the wheel and, in reaction, the body the other way. The upright is unstable;
    the goal is to keep the body up and the machine near the origin. The physics
    is the planar Lagrange model of ``shared/seed/segway_lagrange.md`` (eq. 1.28),
    ``q_ddot = M(q)^-1 f(q, q_dot, u)``, integrated with classic RK4; the
    formulas live in :mod:`segway_gym.sim.physics` as pure functions.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the motor torque as a fraction of
    ``params.max_torque``, so ``u = a * max_torque`` (N·m). Positive torque
    drives the wheel towards +x and pushes the body back towards -phi. Actions
    outside [-1, 1] are clipped; NaN or inf raises ``ValueError`` and leaves the
    state untouched.

    ## Observation Space

    ``Box(float32, (4,))``, the full state:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | wheel position x | -2·track_limit | 2·track_limit | m |
    | 1 | body tilt phi from the upright (+ leans towards +x) | -2·tilt_limit | 2·tilt_limit | rad |
    | 2 | wheel velocity x_dot | -float32 max | float32 max | m/s |
    | 3 | tilt rate phi_dot | -float32 max | float32 max | rad/s |

    The position and tilt bounds are twice the termination limits, so the
    observation that ends an episode is still inside the space.

    ## Rewards

    ``reward = alive_bonus - min(cost, max_cost)`` with the quadratic cost
    ``tilt_weight·phi² + tilt_rate_weight·phi_dot² + position_weight·x²
    + velocity_weight·x_dot² + torque_weight·a²`` on the state after the step
    and the clipped action a. The cost is what LQR minimises, so RL agents and
    the LQR baseline (:mod:`segway_gym.control.controllers`) are scored on one scale.
    With the defaults every step's reward lies in [0, 1]; a 1000-step episode
    that never tilts scores close to 1000.

    ``info`` holds the five cost terms (``cost_tilt``, ``cost_tilt_rate``,
    ``cost_position``, ``cost_velocity``, ``cost_torque``), their sum ``cost``,
    the applied ``torque`` in N·m and the mechanical ``energy`` T + U in J.

    ## Starting State

    Each of x, phi, x_dot, phi_dot is drawn uniformly from ±reset_noise (units
    as above; default ±0.1) through ``self.np_random``.
    ``reset(options={"state": [x, phi, x_dot, phi_dot]})`` starts from an exact
    state instead (four finite numbers with |x| <= track_limit and
    |phi| <= tilt_limit, else ``ValueError``).

    ## Episode End

    * Termination: |phi| > tilt_limit (the body falls; default 0.5 rad, 29°) or
      |x| > track_limit (the Segway leaves the track; default 3 m).
    * Truncation: ``gym.make`` adds ``TimeLimit`` at 1000 steps (10 s at the default dt).

    ## Arguments

    ```python
    import gymnasium as gym
    import segway_gym
    env = gym.make("Segway-v0", render_mode="rgb_array", dt=0.01, tilt_weight=10.0)
    ```

    * ``params``: :class:`~segway_gym.sim.params.SegwayParams` or a dict of its
      fields; the machine (default: a full-size Segway with rider).
    * ``dt``: seconds per ``step`` (default 0.01); the torque is held for dt.
    * ``substeps``: RK4 steps per ``step`` (default 1).
    * ``alive_bonus`` (1.0), ``tilt_weight`` (10.0), ``tilt_rate_weight`` (0.1),
      ``position_weight`` (0.1), ``velocity_weight`` (0.1), ``torque_weight``
      (0.1), ``max_cost`` (1.0): the reward, see Rewards and
      :class:`~segway_gym.envs.reward.RewardWeights`.
    * ``tilt_limit``: rad, |phi| beyond it terminates (default 0.5).
    * ``track_limit``: m, |x| beyond it terminates (default 3.0).
    * ``reset_noise``: one bound for all four state variables or four bounds
      (default 0.1); the start is uniform in ±reset_noise.
    * ``render_mode``: None, ``"human"`` (a pygame window) or ``"rgb_array"``
      (HxWx3 uint8 frames). Rendering needs ``pip install "segway-gym[render]"``.

    Every argument is validated; a bad value raises ``ValueError`` naming it.

    ## Version History

    * v0: Initial version: eq. 1.28 with RK4, the default machine of
      :class:`~segway_gym.sim.params.SegwayParams`, the bounded LQR-shaped reward.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(
        self,
        params: SegwayParams | dict | None = None,
        dt: float = 0.01,
        substeps: int = 1,
        tilt_limit: float = 0.5,
        track_limit: float = 3.0,
        reset_noise: float | Sequence[float] = 0.1,
        render_mode: str | None = None,
        **reward_weights: float,
    ):
        self.task = SegwayTask.from_kwargs(
            params=params, dt=dt, substeps=substeps, tilt_limit=tilt_limit,
            track_limit=track_limit, reset_noise=reset_noise, **reward_weights,
        )
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.task.dt))}

        # Cached for the hot path: locals beat attribute chains in step().
        self._params = self.task.params
        self._weights = self.task.weights
        self._max_torque = self._params.max_torque
        self._tilt_limit = self.task.tilt_limit
        self._track_limit = self.task.track_limit
        self._dt = self.task.dt
        self._substeps = self.task.substeps

        high = self.task.observation_high()
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

        self._state: tuple[float, float, float, float] | None = None
        self._last_torque = 0.0
        self._elapsed_steps = 0
        self._renderer = None

    # Read-only views -----------------------------------------------------------------
    @property
    def state(self) -> np.ndarray | None:
        """float64 copy of ``[x, phi, x_dot, phi_dot]`` (None before the first reset)."""
        return None if self._state is None else np.array(self._state, dtype=np.float64)

    @property
    def params(self) -> SegwayParams:
        return self._params

    @property
    def dt(self) -> float:
        return self.task.dt

    # Gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        if options and "state" in options:
            start = self.task.validate_start(options["state"])
        else:
            start = self.task.sample_start(self.np_random)
        self._state = tuple(float(v) for v in start)
        self._last_torque = 0.0
        self._elapsed_steps = 0
        if self.render_mode == "human":
            self.render()
        # The start's cost terms, with no torque yet, so info has the same keys at reset and step.
        return np.array(self._state, dtype=np.float32), self._info(0.0, cost_terms(self._state, 0.0, self._weights))

    def step(self, action):
        if self._state is None:
            raise ResetNeeded("Call reset() before step().")
        a = action_to_float(action)  # validates before anything changes
        torque = a * self._max_torque
        state = physics.integrate(self._state, torque, self._dt, self._substeps, self._params)
        self._state = state
        self._last_torque = torque
        self._elapsed_steps += 1

        x, phi = state[0], state[1]
        terminated = is_terminal(x, phi, self._tilt_limit, self._track_limit)
        terms = cost_terms(state, a, self._weights)
        cost = terms[0] + terms[1] + terms[2] + terms[3] + terms[4]
        reward = reward_from_cost(cost, self._weights)
        if self.render_mode == "human":
            self.render()
        return np.array(state, dtype=np.float32), reward, terminated, False, self._info(torque, terms, cost)

    def _info(self, torque: float, terms, cost: float | None = None) -> dict[str, float]:
        tilt, tilt_rate, position, velocity, torque_cost = terms
        return {
            "cost_tilt": tilt,
            "cost_tilt_rate": tilt_rate,
            "cost_position": position,
            "cost_velocity": velocity,
            "cost_torque": torque_cost,
            "cost": tilt + tilt_rate + position + velocity + torque_cost if cost is None else cost,
            "torque": torque,
            "energy": physics.mechanical_energy(self._state, self._params),
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'Pass render_mode="rgb_array" or "human" to gym.make("Segway-v0", ...).'
            )
            return None
        if self._state is None:
            raise ResetNeeded("Call reset() before render().")
        if self._renderer is None:
            from segway_gym.envs.rendering import SegwayRenderer

            self._renderer = SegwayRenderer(self._params, self._track_limit, self.metadata["render_fps"])
        self._renderer.draw(self._state, self._last_torque, self._elapsed_steps * self.task.dt)
        if self.render_mode == "human":
            self._renderer.show()
            return None
        return self._renderer.to_array()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
