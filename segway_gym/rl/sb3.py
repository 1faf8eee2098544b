"""An SB3 VecEnv over a native batch (SegwayVectorEnv, TwoWheelVectorEnv): many envs at the cost of one.

Needs stable-baselines3 (``pip install "segway-gym[train]"``)::

    from segway_gym.rl.sb3 import SegwaySB3VecEnv
    venv = SegwaySB3VecEnv(num_envs=16, seed=0)
    model = stable_baselines3.PPO("MlpPolicy", venv)
    turning = SegwaySB3VecEnv(num_envs=16, seed=0, env_id="SegwayPath-v0", goal="path")
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn, VecEnvWrapper

from segway_gym.envs.core.contract import PARAMS_INFO
from segway_gym.envs.registration import family_of


def _rows(info: dict, rows: np.ndarray) -> list[dict[str, Any]]:
    """A vector env's info (arrays over the envs, and dicts of them) as one dict of floats for each env of
    ``rows`` (those a ``_key`` mask leaves out lack ``key``)."""
    infos: list[dict[str, Any]] = [{} for _ in rows]
    for key, values in info.items():
        if key.startswith("_"):
            continue
        mask = info.get(f"_{key}")
        for infos_i, i in zip(infos, rows.tolist(), strict=True):
            if mask is not None and not mask[i]:
                continue
            if isinstance(values, dict):
                infos_i[key] = {name: float(column[i]) for name, column in values.items()}
            else:
                infos_i[key] = float(values[i])
    return infos


class SegwaySB3VecEnv(VecEnv):
    """SB3's VecEnv semantics over one native batch: ``env_id``'s
    (:func:`~segway_gym.envs.registration.batch_class`; the planar :class:`~segway_gym.envs.SegwayVectorEnv` by
    default), built with ``env_kwargs`` (the task's arguments: the id's registered ones are not added here).

    SB3 resets an env in the same step that ends it: the returned observation
    is the new start, ``infos[i]["terminal_observation"]`` the last one, and
    ``infos[i]["TimeLimit.truncated"]`` says the end was the time limit. The
    vector env's partial ``reset_mask`` reset gives exactly that. Only the envs
    that ended get an info of their own (their last step's info as floats, the
    new episode's machine under ``params`` where machines are drawn); the others'
    are empty, since a dict per env and step costs more than the physics at
    thousands of envs. The batch's info of the last step, arrays over the envs,
    is ``last_info``. ``seed(s)``
    takes effect at the next ``reset()``, as for SB3's own VecEnvs.

    ``observe_state=True`` appends each env's true state (the batch's ``state``:
    4 values on a track, 7 on a floor) after its observation, terminal ones
    included: what an asymmetric critic reads in training
    (:mod:`segway_gym.rl.asymmetric`); the actor reads only the leading columns.
    """

    def __init__(self, num_envs: int = 1, seed: int | None = None, env_id: str | None = None,
                 observe_state: bool = False, **env_kwargs: Any):
        family = family_of(env_id)
        self.venv = family.batch_class()(num_envs=num_envs, **env_kwargs)
        self.observe_state = bool(observe_state)
        space = self.venv.single_observation_space
        if self.observe_state:
            from gymnasium import spaces

            state_size = len(family.state_names)  # asymmetric.state_size
            bound = np.finfo(np.float32).max
            space = spaces.Box(np.concatenate([space.low, np.full(state_size, -bound, np.float32)]),
                               np.concatenate([space.high, np.full(state_size, bound, np.float32)]), dtype=np.float32)
        super().__init__(num_envs, space, self.venv.single_action_space)
        self.render_mode = self.venv.render_mode
        self._seed = seed
        self._actions: np.ndarray | None = None
        self.last_info: dict[str, Any] = {}

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None  # a seed applies once; later resets continue the stream
        self._reset_seeds()
        self._reset_options()
        return self._with_state(obs)

    def _with_state(self, obs: np.ndarray) -> np.ndarray:
        """The observations, followed by the true states where ``observe_state`` asks for them."""
        if not self.observe_state:
            return obs
        bound = float(np.finfo(np.float32).max)  # a diverged state as the envs clip their observations: NaN is 0
        state = np.nan_to_num(self.venv.state, nan=0.0, posinf=bound, neginf=-bound)
        return np.concatenate([obs, np.clip(state, -bound, bound).astype(np.float32)], axis=1)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self.last_info = info
        obs = self._with_state(obs)
        done = terminated | truncated
        # Infos only for the envs that ended: one dict per env per step of every key cost more than the physics
        # at thousands of envs (the batch's arrays stay in ``last_info``).
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            ended = np.flatnonzero(done)
            for i, values in zip(ended.tolist(), _rows(info, ended), strict=True):
                infos[i] = values
                values["terminal_observation"] = obs[i].copy()
                values["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            reset_obs, reset_info = self.venv.reset(options={"reset_mask": done})
            obs[done] = self._with_state(reset_obs)[done]
            if PARAMS_INFO in reset_info:  # the new episodes' machines
                for i, values in zip(ended.tolist(), _rows({PARAMS_INFO: reset_info[PARAMS_INFO]}, ended),
                                     strict=True):
                    infos[i].update(values)
        return obs, reward.astype(np.float32), done, infos

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        self._seed = seed
        return [seed] * self.num_envs

    def close(self) -> None:
        self.venv.close()

    def render(self, mode: str | None = None):
        return self.venv.render()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frame = self.venv.render()
        return [frame] + [None] * (self.num_envs - 1)

    # Every env in the batch shares one configuration, so attributes are the batch's.
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"SegwaySB3VecEnv cannot set {attr_name!r}: its envs share one configuration")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class KalmanObservation(VecEnvWrapper):
    """A VecEnv whose observations' readings are a Kalman filter's estimate of the state
    (:class:`segway_gym.control.planar.estimation.KalmanReadings`, designed for ``env_kwargs``'s task): the training
    env of a run with ``observation_filter: kalman``, as :class:`~segway_gym.control.planar.estimation.FilteredPolicy`
    filters in evaluation. The filter follows the actions each env is given; an env that ends starts its
    filter anew, and its ``terminal_observation`` is filtered as the episode's last. With ``residual_scale``
    (``lqg_residual``) the agent's actions are residuals: each env is given lqg's action plus the scaled residual.
    """

    def __init__(self, venv: VecEnv, env_kwargs: dict, residual_scale: float | None = None):
        from segway_gym.control.common import designed_for
        from segway_gym.control.planar.estimation import KalmanReadings
        from segway_gym.envs.planar.task import SegwayTask

        super().__init__(venv)
        self.readings = KalmanReadings(SegwayTask.from_kwargs(**designed_for(env_kwargs)),
                                       residual_scale=residual_scale)
        self.readings.reset(self.num_envs)

    def reset(self) -> np.ndarray:
        self.readings.reset(self.num_envs)
        return self.readings.observe(self.venv.reset())

    def step_async(self, actions: np.ndarray) -> None:
        if self.readings.residual_scale is not None:  # the agent's actions are residuals on lqg's (lqg_residual)
            actions = self.readings.command(actions).astype(np.float32)[:, None]
        self.readings.act(actions)
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, done, infos = self.venv.step_wait()
        if not done.any():
            return self.readings.observe(obs), reward, done, infos
        last = obs.copy()  # an ended env's last reading ends its episode's filter; the returned one starts anew
        for i in np.flatnonzero(done):
            last[i] = infos[i]["terminal_observation"]
        ended = self.readings.observe(last)
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = ended[i]
        self.readings.restart(done)
        return self.readings.observe(obs, rows=done), reward, done, infos
