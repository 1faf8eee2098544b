"""The base env and the base batch: what every family's single env and batch do alike.

As gymnax's ``Environment`` and MuJoCo Playground's ``MjxEnv`` own the loop and leave each env
its step, these own what no family should write again: building the task from the keyword
arguments and the spaces from the task, the render mode's check and the frame rate, the
``state``/``params``/``dt`` views, the guard against stepping or rendering before a reset, the
divergence warning (once per env), and rendering and closing through the family's renderer; the
batch also the compute backend, one generator for the batch, the per-env step counts and the
autoreset flags, and each env's drawn machine (``machines``). A family supplies its task class
(``_task_class``), its reset, step, observation and info, and its drawing (``_new_renderer`` and
``_draw``/``_draw_env``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from segway_gym.envs.core.backends import compute_backend
from segway_gym.envs.core.contract import batch_reset_mask, check_options, check_render_mode, warn_diverged
from segway_gym.sim.validation import integer

RENDERED_ENVS = 16
"""How many of a batch's envs its frame shows, in a grid (one env: the env alone, at the single env's size)."""


class _Simulated:
    """What the single env and the batch share: the task, the views, the guards and the renderer's life."""

    _task_class: ClassVar[type]
    """The family's task (``from_kwargs`` validates the arguments; it makes the spaces)."""

    def _build(self, render_mode: str | None, task_kwargs: dict[str, Any]) -> None:
        self.task = self._task_class.from_kwargs(**task_kwargs)
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.task.dt))}
        self._state = None
        self._warned_divergence = False
        self._renderer = None

    @property
    def dt(self) -> float:
        """The control period (s)."""
        return self.task.dt

    def _require_reset(self, call: str) -> None:
        if self._state is None:
            raise ResetNeeded(f"Call reset() before {call}().")

    def _warn_diverged_once(self) -> None:
        """Say once per env that a state diverged (the episode ends with the worst reward either way)."""
        if not self._warned_divergence:
            self._warned_divergence = True
            warn_diverged()

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class SimulatedEnv(_Simulated, gym.Env[np.ndarray, np.ndarray]):
    """The base of every family's single env (:class:`~segway_gym.envs.SegwayEnv`,
    :class:`~segway_gym.envs.TwoWheelEnv`)."""

    metadata: ClassVar[dict] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    _default_id: ClassVar[str]
    """The id a frame's caption and a warning name when the env was not made by ``gym.make``."""

    def __init__(self, render_mode: str | None, task_kwargs: dict[str, Any]):
        self._build(render_mode, task_kwargs)
        self.observation_space = self.task.observation_space()
        self.action_space = self.task.action_space()
        self._params = self.task.params  # the machine of the current episode
        self._elapsed_steps = 0

    @property
    def state(self) -> np.ndarray | None:
        """float64 copy of the true state, in the order of the family's ``state_names`` (None before the
        first reset)."""
        return None if self._state is None else np.array(self._state, dtype=np.float64)

    @property
    def params(self):
        """The machine of the current episode (the nominal one unless ``param_ranges`` draws it)."""
        return self._params

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                f'Pass render_mode="rgb_array" or "human" to gym.make("{self._env_id()}", ...).'
            )
            return None
        self._require_reset("render")
        if self._renderer is None:
            self._renderer = self._new_renderer()
        self._draw(self._renderer)
        if self.render_mode == "human":
            self._renderer.show()
            return None
        return self._renderer.to_array()

    def _reset_start(self, seed: int | None, options: dict | None) -> np.ndarray | None:
        """What every reset does first: seed the generator, check ``options`` (only ``"state"``), and return the
        given start as (1, state size), or None where the task draws it."""
        gym.Env.reset(self, seed=seed)
        options = check_options(options, ("state",))
        return self.task.validate_start(options["state"])[None] if "state" in options else None

    def _new_renderer(self):
        raise NotImplementedError

    def _draw(self, renderer) -> None:
        raise NotImplementedError

    def _env_id(self) -> str:
        """The id this env was made as (``gym.make`` sets its spec), for what it shows and says."""
        return self.spec.id if self.spec is not None else self._default_id

    def close(self):
        self._close_renderer()


class SimulatedBatch(_Simulated, VectorEnv):
    """The base of every family's batch (:class:`~segway_gym.envs.SegwayVectorEnv`,
    :class:`~segway_gym.envs.TwoWheelVectorEnv`): ``num_envs`` envs in arrays, autoreset on the next step."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 100,
                                "autoreset_mode": AutoresetMode.NEXT_STEP}
    _machine_fields: ClassVar[tuple[str, ...]]
    """The rows of the batch's machine table: the family's parameter fields."""
    _state_size: ClassVar[int]
    """The rows of the batch's state: the family's state components."""

    def __init__(self, num_envs: int, max_episode_steps: int, render_mode: str | None, backend: str,
                 num_threads: int | str, task_kwargs: dict[str, Any]):
        self.num_envs = integer("num_envs", num_envs)
        self.max_episode_steps = integer("max_episode_steps", max_episode_steps)
        self._build(render_mode, task_kwargs)
        self.single_observation_space = self.task.observation_space()
        self.single_action_space = self.task.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.backend, self._threads = compute_backend(backend, num_threads, self.num_envs)
        n = self.num_envs
        self._machine_table = self.task.machine_array(n)  # (fields, n): each env's machine of its episode
        self._machine_rows = self.task.machine.rows
        self._steps = np.zeros(n, dtype=np.int64)  # each env's steps in its episode
        self._prev_done = np.zeros(n, dtype=bool)  # ended last step: restarts on this one (NEXT_STEP)

    @property
    def state(self) -> np.ndarray | None:
        """float64 copy of the true states, shape (num_envs, the family's state size)."""
        return None if self._state is None else self._state.T.copy()

    @property
    def params(self):
        """The nominal machine (each env's own machine is in ``machines``)."""
        return self.task.params

    @property
    def machines(self) -> dict[str, np.ndarray]:
        """Each env's machine of its current episode: {field: array (num_envs,)} (copies)."""
        # Row by row: small copies reuse heap memory, where one block would be fresh pages every step.
        return {name: row.copy() for name, row in zip(self._machine_fields, self._machine_table, strict=True)}

    def _reset_envs(self, seed, options: dict | None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """What every reset does first: seed the batch's one generator (Gymnasium allows a seed per env: the first
        is taken), check ``options`` (``"state"``, ``"reset_mask"``) and make the state on the first reset.
        Returns ``(mask, partial, start)``: the envs to reset, the given mask (None without one), and their given
        starts (len(mask), state size), or None where the task draws them."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        VectorEnv.reset(self, seed=seed)
        options = check_options(options, ("state", "reset_mask"))
        mask, partial = batch_reset_mask(options, self.num_envs, self._state is not None)
        start = None
        if "state" in options:
            start = self.task.validate_start(options["state"], shape=(self.num_envs, self._state_size))[mask]
        if self._state is None:
            self._state = np.zeros((self._state_size, self.num_envs))
        return mask, partial, start

    def _restarting(self) -> np.ndarray | None:
        """The envs that ended last step and restart on this one (NEXT_STEP autoreset), or None."""
        return np.flatnonzero(self._prev_done) if self._prev_done.any() else None

    def _end_step(self, reward: np.ndarray, terminated: np.ndarray, restarted: np.ndarray | None) -> np.ndarray:
        """A step's autoreset bookkeeping: each env's truncation at ``max_episode_steps``, reward 0 and both flags
        False for the ``restarted`` envs, and which envs restart on the next step. Returns ``truncated``."""
        truncated = self._steps >= self.max_episode_steps
        if restarted is not None:
            reward[restarted] = 0.0
            terminated[restarted] = False
            truncated[restarted] = False
        self._prev_done = terminated | truncated
        return truncated

    def render(self):
        """An rgb_array frame: the env itself for num_envs == 1, else a grid of the first (up to 16)."""
        if self.render_mode is None:
            return None
        self._require_reset("render")
        from segway_gym.envs.core.drawing import tile

        shown = min(self.num_envs, RENDERED_ENVS)
        if self._renderer is None:
            self._renderer = self._new_renderer(alone=shown == 1)

        def frame(i: int) -> np.ndarray:
            self._draw_env(self._renderer, i)
            return self._renderer.to_array()

        return tile(frame, shown)

    def _new_renderer(self, alone: bool):
        raise NotImplementedError

    def _draw_env(self, renderer, i: int) -> None:
        raise NotImplementedError

    def close_extras(self, **kwargs):
        self._close_renderer()


__all__ = ["RENDERED_ENVS", "SimulatedBatch", "SimulatedEnv"]
