"""Policies with memory: a history of their readings (the last ``frame_stack`` observations side by side), or the
state of a recurrent policy (an LSTM's, ``ppo_lstm``).

A policy trained with ``frame_stack: N`` (RL Zoo's key; SB3's ``VecFrameStack``
over the training env) maps the last N observations, oldest first, to its action,
with zeros in place of the readings before an episode's first. Exported, it stays
a pure function of that stacked input (``.npz``, ``.onnx`` and ``.c`` take N times
the env's observation); :class:`FrameStacked` is the shell that keeps the history
for it, so that it acts on the env's own observations, one step at a time. Like
the planar envs' stateful baselines (``lqr_delay``, ``lqg``), the shell is reset
with ``reset(num_envs)`` at the start of every batch of episodes (the evaluation
does this); an episode that restarts alone needs ``reset_env(i)``.

A recurrent policy exports as a pure function with explicit state,
``step(obs, state) -> (action, state)`` (``.npz``, ``.onnx``; the ``.c`` file's
``segway_policy_reset`` and ``segway_policy_step``), its state zeros at an
episode's start as RecurrentPPO's; :class:`Recurrent` is the shell that keeps
each env's state between the steps, reset alike.

>>> import numpy as np
>>> history = StackedObservations(3, 2)
>>> history.push(np.array([[1.0, 2.0]])).tolist()      # the first reading, after zeros
[[0.0, 0.0, 0.0, 0.0, 1.0, 2.0]]
>>> history.push(np.array([[3.0, 4.0]])).tolist()
[[0.0, 0.0, 1.0, 2.0, 3.0, 4.0]]
"""

from __future__ import annotations

import numpy as np

from segway_gym.export.policy import ExportError


class StackedObservations:
    """The last ``n_stack`` observations of ``size`` values of each env of a batch, as SB3's VecFrameStack stacks
    flat observations: oldest first, the newest in the last ``size`` columns, zeros before the first."""

    def __init__(self, n_stack: int, size: int):
        self.n_stack, self.size = int(n_stack), int(size)
        self.stack: np.ndarray | None = None

    def reset(self, num_envs: int) -> None:
        self.stack = np.zeros((num_envs, self.n_stack * self.size), dtype=np.float32)

    def reset_env(self, index: int) -> None:
        """Forget env ``index``'s history (its episode restarted)."""
        if self.stack is not None:
            self.stack[index] = 0.0

    def push(self, observations: np.ndarray) -> np.ndarray:
        """Add a batch of readings (N, size) and return the stacked batch (N, n_stack × size) (a copy); a batch of
        another size than the last starts a new history (N episodes beginning)."""
        observations = np.asarray(observations, dtype=np.float32)
        if self.stack is None or len(self.stack) != len(observations):
            self.reset(len(observations))
        self.stack[:, :-self.size] = self.stack[:, self.size:].copy()
        self.stack[:, -self.size:] = observations[:, :self.size]
        return self.stack.copy()


class FrameStacked:
    """A policy of stacked observations (:attr:`policy`, of ``n_stack`` × the env's observation) acting on the
    env's observations one step at a time: it keeps their history (:class:`StackedObservations`)."""

    def __init__(self, policy, n_stack: int):
        size = int(policy.observation_size)
        if n_stack < 1 or size % n_stack:
            raise ExportError(f"a policy of {size} observations cannot stack {n_stack} of them")
        self.policy, self.n_stack = policy, int(n_stack)
        self.observation_size = size // self.n_stack  # what it reads of each observation: the leading columns
        self.action_size = getattr(policy, "action_size", None)
        self.metadata = getattr(policy, "metadata", {})
        self.history = StackedObservations(self.n_stack, self.observation_size)

    def reset(self, num_envs: int) -> None:
        self.history.reset(num_envs)

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        stacked = self.history.push(np.atleast_2d(obs)[:, :self.observation_size])
        actions = self.policy(stacked)
        return actions[0] if single else actions


def with_history(policy):
    """``policy`` in a :class:`FrameStacked` shell when its metadata says it was trained on ``frame_stack`` > 1
    observations; otherwise ``policy`` itself."""
    n_stack = int((getattr(policy, "metadata", None) or {}).get("frame_stack", 1) or 1)
    return FrameStacked(policy, n_stack) if n_stack > 1 else policy


class Recurrent:
    """A policy with state (``step(obs, state) -> (actions, state)``, ``initial_state(n)``, ``state_size``: an
    exported recurrent policy) acting on the env's observations one step at a time: it keeps each env's state,
    from the zeros of an episode's start."""

    def __init__(self, policy):
        self.policy = policy
        self.observation_size = policy.observation_size
        self.action_size = getattr(policy, "action_size", None)
        self.metadata = getattr(policy, "metadata", {})
        self.state: np.ndarray | None = None

    def reset(self, num_envs: int) -> None:
        self.state = self.policy.initial_state(num_envs)

    def reset_env(self, index: int) -> None:
        """Start env ``index``'s state afresh (its episode restarted)."""
        if self.state is not None:
            self.state[index] = 0.0

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        if self.state is None or len(self.state) != len(obs):  # a batch of another size: new episodes
            self.reset(len(obs))
        actions, self.state = self.policy.step(obs, self.state)
        return actions[0] if single else actions


def with_memory(policy):
    """``policy`` in the shell its memory needs: :class:`FrameStacked` when its metadata says it was trained on
    ``frame_stack`` > 1 observations, :class:`Recurrent` when it has a state; otherwise ``policy`` itself."""
    if getattr(policy, "state_size", 0):
        return Recurrent(policy)
    return with_history(policy)
