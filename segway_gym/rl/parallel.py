"""PPO at the speed of the batch: SB3's PPO with a rollout loop and buffer made for thousands of envs in one batch.

SB3's PPO spends, at thousands of envs, more time on each env's Python than on the
physics: its rollout loop walks every env's info each step and bootstraps each
timed-out env with a forward pass of its own, and its buffer copies each rollout
from numpy into torch minibatch by minibatch. :class:`BatchPPO` is SB3's PPO, the
same objective, update and saved files, with those two parts replaced:

* :meth:`BatchPPO.collect_rollouts` touches only the envs that ended (their infos,
  and one batched value of all the timed-out envs' last observations), so that a
  step's Python does not grow with the number of envs;
* :class:`BatchRolloutBuffer` keeps the rollout as torch tensors on the model's
  device (``--device cuda`` puts it on the GPU with the policy), computes the
  advantages there, and draws each minibatch by indexing them: no copy back to
  numpy, none per minibatch.

Everything else is SB3's: ``BatchPPO.load`` reads a PPO zip and ``PPO.load`` reads
a BatchPPO one, the policies (the mirror actors, the asymmetric critic) are SB3
policies, and the callbacks see what PPO's see. train.py's ``--algo ppo`` trains
with it; the comparison with SB3's own loop and with rsl-rl's PPO is in
``docs/speed.md`` ("Training at the speed of the batch").

>>> from segway_gym.rl.sb3 import SegwaySB3VecEnv
>>> model = BatchPPO("MlpPolicy", SegwaySB3VecEnv(num_envs=256, seed=0), n_steps=8, batch_size=1024, seed=0)
>>> model.learn(4096).num_timesteps
4096
>>> model.rollout_buffer.observations.shape   # (n_steps, n_envs, observation): torch, on model.device
torch.Size([8, 256, 4])
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import RolloutBufferSamples


class BatchRolloutBuffer(RolloutBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.RolloutBuffer` as torch tensors on ``device``.

    The same fields, shapes (``(n_steps, n_envs, ...)``) and GAE(λ) advantages as SB3's; ``add`` takes the
    policy's tensors as they are (and numpy arrays through ``torch.from_numpy``), and ``get`` yields minibatches
    indexed out of the whole rollout on the device. ``values`` and ``returns`` are also readable as numpy (what
    PPO's explained variance reads), through ``value_tensor`` and ``return_tensor``.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space,
                 device: torch.device | str = "auto", gae_lambda: float = 1, gamma: float = 0.99, n_envs: int = 1):
        if not isinstance(observation_space, spaces.Box) or not isinstance(action_space, spaces.Box):
            raise ValueError(f"BatchRolloutBuffer holds Box observations and actions, got {observation_space} and "
                             f"{action_space}")
        super().__init__(buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs)

    def reset(self) -> None:
        shape = (self.buffer_size, self.n_envs)
        zeros = lambda *tail: torch.zeros(*shape, *tail, dtype=torch.float32, device=self.device)  # noqa: E731
        self.observations = zeros(*self.obs_shape)
        self.actions = zeros(self.action_dim)
        self.rewards, self.episode_starts, self.log_probs = zeros(), zeros(), zeros()
        self.value_tensor, self.advantages, self.return_tensor = zeros(), zeros(), zeros()
        self.generator_ready = False
        self.pos, self.full = 0, False

    # PPO.train's explained variance reads these as arrays, once per update.
    @property
    def values(self) -> np.ndarray:
        return self.value_tensor.cpu().numpy()

    @property
    def returns(self) -> np.ndarray:
        return self.return_tensor.cpu().numpy()

    def _tensor(self, data) -> torch.Tensor:
        """``data`` (a tensor, or an array viewed without a copy) on the buffer's device, as float32."""
        tensor = data if isinstance(data, torch.Tensor) else torch.from_numpy(np.asarray(data))
        return tensor.to(self.device, torch.float32)

    def add(self, obs, action, reward, episode_start, value: torch.Tensor, log_prob: torch.Tensor) -> None:
        step = self.pos
        self.observations[step] = self._tensor(obs).reshape(self.n_envs, *self.obs_shape)
        self.actions[step] = self._tensor(action).reshape(self.n_envs, self.action_dim)
        self.rewards[step] = self._tensor(reward).reshape(self.n_envs)
        self.episode_starts[step] = self._tensor(episode_start).reshape(self.n_envs)
        self.value_tensor[step] = value.detach().reshape(self.n_envs)
        self.log_probs[step] = log_prob.detach().reshape(self.n_envs)
        self.pos += 1
        self.full = self.pos == self.buffer_size

    def compute_returns_and_advantage(self, last_values: torch.Tensor, dones) -> None:
        """GAE(λ) as SB3 computes it, on the device: the advantages, and the returns as advantages + values."""
        next_values = last_values.detach().reshape(self.n_envs).to(self.device, torch.float32)
        next_non_terminal = 1.0 - self._tensor(dones).reshape(self.n_envs)
        running = torch.zeros(self.n_envs, device=self.device)
        for step in reversed(range(self.buffer_size)):
            delta = self.rewards[step] + self.gamma * next_values * next_non_terminal - self.value_tensor[step]
            running = delta + self.gamma * self.gae_lambda * next_non_terminal * running
            self.advantages[step] = running
            next_values, next_non_terminal = self.value_tensor[step], 1.0 - self.episode_starts[step]
        self.return_tensor = self.advantages + self.value_tensor

    def get(self, batch_size: int | None = None) -> Generator[RolloutBufferSamples, None, None]:
        assert self.full, "the rollout is not complete"
        total = self.buffer_size * self.n_envs
        flat = (self.observations.reshape(total, *self.obs_shape), self.actions.reshape(total, self.action_dim),
                self.value_tensor.reshape(total), self.log_probs.reshape(total), self.advantages.reshape(total),
                self.return_tensor.reshape(total))
        order = torch.randperm(total, device=self.device)
        size = total if batch_size is None else batch_size
        for start in range(0, total, size):
            rows = order[start:start + size]
            yield RolloutBufferSamples(*(tensor[rows] for tensor in flat))


class BatchPPO(PPO):
    """SB3's PPO whose rollout loop does no work per env but for the envs that ended (module docstring), over a
    :class:`BatchRolloutBuffer` unless ``rollout_buffer_class`` names another. Every argument is PPO's."""


    def _setup_model(self) -> None:
        # The buffer class is chosen here rather than saved, so that a BatchPPO zip is a PPO zip.
        default = self.rollout_buffer_class is None
        if default:
            self.rollout_buffer_class = BatchRolloutBuffer
        super()._setup_model()
        if default:
            self.rollout_buffer_class = None

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        """SB3's rollout of ``n_rollout_steps`` steps of every env, with the same callbacks, clipping and
        bootstrapping at the time limit (r += γ·V(terminal observation)), done for all the timed-out envs of a
        step in one forward pass."""
        assert self._last_obs is not None, "no previous observation"
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        if self.use_sde:
            self.policy.reset_noise(env.num_envs)
        callback.on_rollout_start()
        low, high = self.action_space.low, self.action_space.high
        dones = self._last_episode_starts
        for n_steps in range(n_rollout_steps):
            if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                self.policy.reset_noise(env.num_envs)
            with torch.no_grad():
                actions, values, log_probs = self.policy(torch.as_tensor(self._last_obs, device=self.device))
            actions = actions.cpu().numpy()
            sent = self.policy.unscale_action(actions) if self.policy.squash_output else np.clip(actions, low, high)
            new_obs, rewards, dones, infos = env.step(sent)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            ended = np.flatnonzero(dones)
            self._update_info_buffer(infos, dones, ended)
            timed_out = [i for i in ended.tolist() if infos[i].get("TimeLimit.truncated", False)
                         and infos[i].get("terminal_observation") is not None]
            if timed_out:
                last = np.stack([infos[i]["terminal_observation"] for i in timed_out])
                with torch.no_grad():
                    last_values = self.policy.predict_values(torch.as_tensor(last, device=self.device))
                rewards = rewards.copy()
                rewards[timed_out] += self.gamma * last_values.reshape(-1).cpu().numpy()
            rollout_buffer.add(self._last_obs, actions, rewards, self._last_episode_starts, values, log_probs)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with torch.no_grad():
            values = self.policy.predict_values(torch.as_tensor(new_obs, device=self.device))
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _update_info_buffer(self, infos, dones=None, ended=None) -> None:
        """SB3's episode and success records, read from the envs that ended only (``ended``: their indices)."""
        if ended is None:  # SB3's own callers (learn's first call): every env
            super()._update_info_buffer(infos, dones)
            return
        for i in ended.tolist():
            episode, success = infos[i].get("episode"), infos[i].get("is_success")
            if episode is not None:
                self.ep_info_buffer.append(episode)
            if success is not None:
                self.ep_success_buffer.append(success)
