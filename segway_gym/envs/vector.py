"""SegwayVectorEnv: many Segways stepped at once with the same physics functions."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import DependencyNotInstalled, ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from segway_gym.envs.reward import COST_TERMS, cost_terms, reward_from_cost
from segway_gym.envs.task import SegwayTask, check_render_mode, is_terminal, positive_int
from segway_gym.sim import physics
from segway_gym.sim.params import SegwayParams

BACKENDS = ("auto", "numpy", "numba")
AUTO_NUMBA_MIN_ENVS = 256


def _resolve_backend(backend: str, num_envs: int) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return backend
    try:
        import numba  # noqa: F401
    except ImportError as error:
        if backend == "numba":
            raise DependencyNotInstalled('backend="numba" needs numba: pip install "segway-gym[fast]"') from error
        return "numpy"
    return "numba" if backend == "numba" or num_envs >= AUTO_NUMBA_MIN_ENVS else "numpy"


class SegwayVectorEnv(VectorEnv):
    """``num_envs`` independent Segway-v0 environments in one numpy batch.

    Each env is the MDP of :class:`~segway_gym.envs.SegwayEnv`, built from the
    same keyword arguments and stepped by the same functions of
    :mod:`segway_gym.sim.physics` (here with numpy's ``sin``/``cos``), so env i
    follows a single ``SegwayEnv`` to float round-off given the same start
    and actions.

    * Autoreset: ``AutoresetMode.NEXT_STEP``, as ``CartPoleVectorEnv``: the
      step after an env terminates or truncates resets it (its action is
      ignored, reward 0, both flags False) and returns its new start.
      ``reset(options={"reset_mask": mask})`` resets only the masked envs.
    * Truncation: per env, after ``max_episode_steps`` steps.
    * ``reset(options={"state": array of shape (num_envs, 4)})`` sets exact starts.
    * ``info``: the same keys as the single env, each an array over the envs.
    * Actions of shape (num_envs, 1) or (num_envs,); clipped to [-1, 1]; a
      wrong shape, NaN or inf raises ``ValueError`` and changes no env.

    * ``backend``: ``"numpy"`` evaluates the physics functions on arrays;
      ``"numba"`` runs the same functions compiled, in parallel over the cores
      (:mod:`segway_gym.envs.kernels`, needs ``segway-gym[fast]``); ``"auto"``
      (default) takes numba when it is installed and ``num_envs >= 256``,
      where it pays for its import (~0.5 s). Both give the same numbers.

    Made by ``gym.make_vec("Segway-v0", num_envs=N, vectorization_mode="vector_entry_point")``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 1000,
        params: SegwayParams | dict | None = None,
        dt: float = 0.01,
        substeps: int = 1,
        tilt_limit: float = 0.5,
        track_limit: float = 3.0,
        reset_noise: float | Sequence[float] = 0.1,
        render_mode: str | None = None,
        backend: str = "auto",
        **reward_weights: float,
    ):
        self.num_envs = positive_int("num_envs", num_envs)
        self.max_episode_steps = positive_int("max_episode_steps", max_episode_steps)
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.task = SegwayTask.from_kwargs(
            params=params, dt=dt, substeps=substeps, tilt_limit=tilt_limit,
            track_limit=track_limit, reset_noise=reset_noise, **reward_weights,
        )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.task.dt))}

        high = self.task.observation_high()
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        self.backend = _resolve_backend(backend, self.num_envs)
        if self.backend == "numba":
            from segway_gym.envs import kernels

            self._kernels = kernels
            self._params_tuple = kernels.as_tuple(self.task.params, kernels.ParamsTuple)
            self._weights_tuple = kernels.as_tuple(self.task.weights, kernels.WeightsTuple)

        self._state: np.ndarray | None = None  # (4, num_envs): rows x, phi, x_dot, phi_dot
        self._torque = np.zeros(self.num_envs)
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._prev_done = np.zeros(self.num_envs, dtype=bool)
        self._renderer = None

    @property
    def state(self) -> np.ndarray | None:
        """float64 copy of the states, shape (num_envs, 4)."""
        return None if self._state is None else self._state.T.copy()

    @property
    def params(self) -> SegwayParams:
        return self.task.params

    @property
    def dt(self) -> float:
        return self.task.dt

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if isinstance(seed, (list, tuple)):
            # Gymnasium's vector API allows one seed per env; the batch has one generator.
            seed = seed[0]
        super().reset(seed=seed)
        options = options or {}
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        mask = options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != bool:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if self._state is None:
                raise ResetNeeded("Call reset() without a reset_mask first.")
        else:
            mask = np.ones(self.num_envs, dtype=bool)
        if "state" in options:
            start = self.task.validate_start(options["state"], shape=(self.num_envs, 4))[mask]
        else:
            start = self.task.sample_start(self.np_random, int(mask.sum()))
        if self._state is None:
            self._state = np.zeros((4, self.num_envs))
        self._state[:, mask] = start.T
        self._torque[mask] = 0.0
        self._steps[mask] = 0
        self._prev_done[mask] = False
        obs, _, _, info = self._observe(np.zeros(self.num_envs))
        return obs, info

    def step(self, actions):
        if self._state is None:
            raise ResetNeeded("Call reset() before step().")
        a = self._validate_actions(actions)
        resetting = self._prev_done
        torque = a * self.task.params.max_torque
        self._advance(torque)
        self._steps += 1
        if resetting.any():
            count = int(resetting.sum())
            self._state[:, resetting] = self.task.sample_start(self.np_random, count).T
            self._steps[resetting] = 0
            a[resetting] = 0.0
            torque[resetting] = 0.0
        self._torque = torque

        obs, reward, terminated, info = self._observe(a)
        truncated = self._steps >= self.max_episode_steps
        if resetting.any():
            reward[resetting] = 0.0
            terminated[resetting] = False
            truncated[resetting] = False
        self._prev_done = terminated | truncated
        return obs, reward, terminated, truncated, info

    def _advance(self, torque: np.ndarray) -> None:
        """Integrate every env over dt in place, with the same physics functions on either backend."""
        if self.backend == "numba":
            self._kernels.integrate(self._state, torque, self.task.dt, self.task.substeps, self._params_tuple)
            return
        stepped = physics.integrate(tuple(self._state), torque, self.task.dt, self.task.substeps,
                                    self.task.params, np.sin, np.cos)
        for row, values in enumerate(stepped):
            self._state[row] = values

    def _validate_actions(self, actions) -> np.ndarray:
        try:
            a = np.array(actions, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"actions must be numbers of shape ({self.num_envs}, 1), got {actions!r}") from error
        if a.shape not in ((self.num_envs, 1), (self.num_envs,)):
            raise ValueError(f"actions must have shape ({self.num_envs}, 1) or ({self.num_envs},), got {a.shape}")
        a = a.reshape(self.num_envs)
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.isfinite(a))
            raise ValueError(f"actions must be finite; envs {bad[:10].tolist()} got NaN or inf")
        return np.clip(a, -1.0, 1.0, out=a)

    def _observe(self, a: np.ndarray):
        """(obs, reward, terminated, info) of the current states under the clipped actions ``a``."""
        task, n = self.task, self.num_envs
        if self.backend == "numba":
            obs, terms = np.empty((n, 4), dtype=np.float32), np.empty((6, n))
            energy, reward, terminated = np.empty(n), np.empty(n), np.empty(n, dtype=bool)
            self._kernels.observe(self._state, a, self._params_tuple, self._weights_tuple, task.tilt_limit,
                                  task.track_limit, obs, terms, energy, reward, terminated)
            cost = terms[5]
        else:
            state = tuple(self._state)
            terms = cost_terms(state, a, task.weights)
            cost = terms[0] + terms[1] + terms[2] + terms[3] + terms[4]
            reward = reward_from_cost(cost, task.weights, np.minimum)
            energy = physics.mechanical_energy(state, task.params, np.cos)
            terminated = is_terminal(state[0], state[1], task.tilt_limit, task.track_limit)
            obs = self._state.T.astype(np.float32)
        info = dict(zip(COST_TERMS, terms[:5], strict=True))
        info["cost"] = cost
        info["torque"] = self._torque.copy()
        info["energy"] = energy
        return obs, reward, terminated, info

    def render(self):
        """An rgb_array frame: the env itself for num_envs == 1, else a grid of the first (up to 16)."""
        if self.render_mode is None:
            return None
        if self._state is None:
            raise ResetNeeded("Call reset() before render().")
        from segway_gym.envs.rendering import SegwayRenderer

        shown = min(self.num_envs, 16)
        columns = int(np.ceil(np.sqrt(shown)))
        rows = int(np.ceil(shown / columns))
        if self._renderer is None:
            size = (600, 400) if shown == 1 else (300, 200)
            self._renderer = SegwayRenderer(self.task.params, self.task.track_limit,
                                            self.metadata["render_fps"], *size)
        tiles = []
        for i in range(rows * columns):
            if i < shown:
                self._renderer.draw(self._state[:, i], self._torque[i], self._steps[i] * self.task.dt)
                tiles.append(self._renderer.to_array())
            else:
                tiles.append(np.full_like(tiles[0], 255))
        grid = [np.concatenate(tiles[r * columns:(r + 1) * columns], axis=1) for r in range(rows)]
        return np.concatenate(grid, axis=0)

    def close_extras(self, **kwargs):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
