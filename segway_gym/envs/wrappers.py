"""Gymnasium wrappers for training: reward shaping that RL Baselines3 Zoo can apply from a hyperparameter file.

The packaged hyperparameter files shape the training reward with
:class:`ShapedReward` and shorten its episodes with Gymnasium's ``TimeLimit``,
both as RL Zoo's ``env_wrapper`` entries::

    env_wrapper:
      - gymnasium.wrappers.TimeLimit: {max_episode_steps: 250}
      - segway_gym.envs.wrappers.ShapedReward: {position_weight: 1.0, velocity_weight: 1.0}

train.py reads the same entries and gives its batched env the same task:
:func:`as_env_kwargs` turns each into the env arguments it equals.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym

from segway_gym.envs.actions import validate_single
from segway_gym.envs.reward import RewardWeights, cost_terms, reward_from_cost, total_cost


class ShapedReward(gym.Wrapper):
    """The env's reward with some weights changed, exactly as if the env had been made with them.

    The reward is recomputed from the true state after the step and the clipped
    action, with the env's own weights but those given here (any
    :class:`~segway_gym.envs.reward.RewardWeights` field: ``position_weight=1.0``,
    say). Termination and ``info`` (the env's own cost terms) are unchanged.
    Training with it and scoring with the env's own reward is how the tuned
    configurations make the slow return to x = 0 worth learning.

    >>> import gymnasium as gym, numpy as np, segway_gym
    >>> shaped = ShapedReward(gym.make("Segway-v0"), position_weight=1.0)
    >>> direct = gym.make("Segway-v0", position_weight=1.0)
    >>> _ = shaped.reset(seed=0), direct.reset(seed=0)
    >>> bool(shaped.step(np.array([0.3]))[1] == direct.step(np.array([0.3]))[1])
    True
    """

    def __init__(self, env: gym.Env, **weights: float):
        super().__init__(env)
        unknown = set(weights) - {f.name for f in dataclasses.fields(RewardWeights)}
        if unknown:
            raise TypeError(f"ShapedReward: unexpected weight(s) {', '.join(sorted(unknown))}")
        self.weights = dataclasses.replace(env.unwrapped.task.weights, **weights)
        self.shaping = dict(weights)

    def step(self, action):
        a = validate_single(action)
        obs, _, terminated, truncated, info = self.env.step(action)
        terms = cost_terms(tuple(self.env.unwrapped.state), a, self.weights)
        return obs, reward_from_cost(total_cost(terms), self.weights), terminated, truncated, info


WRAPPERS = {"gymnasium.wrappers.TimeLimit": "TimeLimit", "segway_gym.envs.wrappers.ShapedReward": "ShapedReward"}
"""The env_wrapper entries that train.py's batched env knows how to equal."""


def as_env_kwargs(entries: Any) -> dict[str, Any]:
    """The env (and batch) keyword arguments that RL Zoo ``env_wrapper`` entries amount to.

    ``TimeLimit(max_episode_steps=n)`` is ``max_episode_steps=n``, ``ShapedReward(**weights)`` the weights.
    Raises ValueError for an entry the batched env cannot equal (it runs no per-env wrappers).
    """
    if entries is None:
        return {}
    entries = entries if isinstance(entries, list) else [entries]
    kwargs: dict[str, Any] = {}
    for entry in entries:
        name, arguments = (next(iter(entry.items())) if isinstance(entry, dict) and len(entry) == 1
                           else (entry, {}))
        if not isinstance(name, str) or name not in WRAPPERS:
            raise ValueError(f"env_wrapper {entry!r}: the batched env equals only {', '.join(WRAPPERS)}; "
                             f"use --vec-env dummy or subproc for other wrappers")
        if not isinstance(arguments, dict):
            raise ValueError(f"env_wrapper {name}: its arguments must be a mapping, got {arguments!r}")
        if WRAPPERS[name] == "TimeLimit":
            if set(arguments) != {"max_episode_steps"}:
                raise ValueError(f"env_wrapper {name}: expected only max_episode_steps, got {arguments!r}")
            kwargs["max_episode_steps"] = arguments["max_episode_steps"]
        else:
            unknown = set(arguments) - {f.name for f in dataclasses.fields(RewardWeights)}
            if unknown:
                raise ValueError(f"env_wrapper {name}: unexpected weight(s) {', '.join(sorted(unknown))}")
            kwargs.update(arguments)
    return kwargs


def wrapper_class(entries: Any):
    """A callable env -> wrapped env for the dummy and subproc VecEnvs, as RL Zoo builds from env_wrapper."""
    if entries is None:
        return None
    import importlib

    entries = entries if isinstance(entries, list) else [entries]
    steps = []
    for entry in entries:
        name, arguments = (next(iter(entry.items())) if isinstance(entry, dict) else (entry, {}))
        module, _, cls = str(name).rpartition(".")
        try:
            steps.append((getattr(importlib.import_module(module), cls), dict(arguments or {})))
        except (ImportError, AttributeError, ValueError):
            raise ValueError(f"env_wrapper {name!r}: no such class") from None

    def wrap(env):
        for cls, arguments in steps:
            env = cls(env, **arguments)
        return env

    return wrap
