"""Gymnasium wrappers for training: shaping that RL Baselines3 Zoo can apply from a hyperparameter file.

The packaged hyperparameter files shape the training reward with
:class:`ShapedReward` and shorten its episodes with :class:`ShorterEpisodes`,
both as RL Zoo's ``env_wrapper`` entries::

    env_wrapper:
      - segway_gym.envs.wrappers.ShapedReward: {position_weight: 1.0, velocity_weight: 1.0}
      - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}

train.py reads the same entries and gives its batched env the same task:
:func:`as_env_kwargs` turns each into the env arguments it equals.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym

from segway_gym.envs.core import commands
from segway_gym.envs.core.actions import validate_single
from segway_gym.envs.core.reward import reward_from_cost
from segway_gym.envs.planar.reward import RewardWeights, cost_terms, total_cost
from segway_gym.sim.validation import importable_class


class ShapedReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The env's reward with some weights changed, exactly as if the env had been made with them.

    The reward is recomputed from the true state after the step and the clipped
    action, with the env's own weights but those given here (any
    :class:`~segway_gym.envs.planar.reward.RewardWeights` field: ``position_weight=1.0``,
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
        gym.utils.RecordConstructorArgs.__init__(self, **weights)  # env.spec records the wrapper (gym.make_vec)
        gym.Wrapper.__init__(self, env)
        unknown = set(weights) - {f.name for f in dataclasses.fields(RewardWeights)}
        if unknown:
            raise TypeError(f"ShapedReward: unexpected weight(s) {', '.join(sorted(unknown))}")
        self.weights = dataclasses.replace(env.unwrapped.task.weights, **weights)
        self.shaping = dict(weights)

    def step(self, action):
        a = validate_single(action)
        obs, _, terminated, truncated, info = self.env.step(action)
        # A tracking task scores the step against the command in force during it (info["command"]).
        references = commands.cost_references(self.env.unwrapped.task.commands.kind, info.get("command", 0.0))
        terms = cost_terms(tuple(self.env.unwrapped.state), a, self.weights, *references)
        return obs, reward_from_cost(total_cost(terms), self.weights), terminated, truncated, info


class ShorterEpisodes(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Episodes cut at ``max_episode_steps`` by the env's own ``TimeLimit``, which this shortens.

    SB3 (and so RL Zoo) puts its ``Monitor`` around the env that ``gym.make``
    returns and the ``env_wrapper`` entries around the Monitor. A second
    ``TimeLimit`` there would end episodes the Monitor never sees: SB3's
    ``evaluate_policy`` then waits forever for an episode that balances to end.
    Shortening the limit inside keeps the Monitor's episodes the real ones.

    >>> import gymnasium as gym, segway_gym
    >>> env = ShorterEpisodes(gym.make("Segway-v0"), max_episode_steps=3)
    >>> _ = env.reset(seed=0)
    >>> [env.step([0.0])[3] for _ in range(3)]
    [False, False, True]
    """

    def __init__(self, env: gym.Env, max_episode_steps: int):
        gym.utils.RecordConstructorArgs.__init__(self, max_episode_steps=max_episode_steps)
        gym.Wrapper.__init__(self, env)
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int) or max_episode_steps < 1:
            raise ValueError(f"ShorterEpisodes: max_episode_steps must be a positive integer, "
                             f"got {max_episode_steps!r}")
        inner = env
        while not isinstance(inner, gym.wrappers.TimeLimit):
            if not isinstance(inner, gym.Wrapper):
                raise ValueError("ShorterEpisodes: the env has no TimeLimit to shorten (make it with gym.make)")
            inner = inner.env
        if max_episode_steps > inner._max_episode_steps:
            raise ValueError(f"ShorterEpisodes: max_episode_steps {max_episode_steps} is longer than the env's "
                             f"{inner._max_episode_steps}; pass max_episode_steps to gym.make instead")
        inner._max_episode_steps = max_episode_steps  # TimeLimit reads it at every step
        self.max_episode_steps = max_episode_steps


WRAPPERS = {"segway_gym.envs.wrappers.ShapedReward": "ShapedReward",
            "segway_gym.envs.wrappers.ShorterEpisodes": "ShorterEpisodes"}
"""The env_wrapper entries that train.py's batched env knows how to equal."""


def entries(spec: Any) -> list[tuple[str, dict]]:
    """RL Zoo's ``env_wrapper`` (one entry or a list; each a dotted class name, or ``{name: {arguments}}``) as
    (name, arguments) pairs; ValueError naming a malformed entry, and checking the arguments of the wrappers
    here (:data:`WRAPPERS`), so that a bad weight is refused before anything trains."""
    if spec is None:
        return []
    pairs = []
    for entry in spec if isinstance(spec, list) else [spec]:
        name, arguments = next(iter(entry.items())) if isinstance(entry, dict) and len(entry) == 1 else (entry, {})
        if not isinstance(name, str):
            raise ValueError(f"env_wrapper {entry!r}: expected a wrapper's dotted class name, or {{name: {{...}}}}")
        if not isinstance(arguments, dict):
            raise ValueError(f"env_wrapper {name}: its arguments must be a mapping, got {arguments!r}")
        if WRAPPERS.get(name) == "ShorterEpisodes" and set(arguments) != {"max_episode_steps"}:
            raise ValueError(f"env_wrapper {name}: expected only max_episode_steps, got {arguments!r}")
        if WRAPPERS.get(name) == "ShapedReward":
            unknown = set(arguments) - {f.name for f in dataclasses.fields(RewardWeights)}
            if unknown:
                raise ValueError(f"env_wrapper {name}: unexpected weight(s) {', '.join(sorted(unknown))}")
        pairs.append((name, arguments))
    return pairs


def as_env_kwargs(spec: Any) -> dict[str, Any]:
    """The env (and batch) keyword arguments that RL Zoo ``env_wrapper`` entries amount to.

    ``ShorterEpisodes(max_episode_steps=n)`` is ``max_episode_steps=n``, ``ShapedReward(**weights)`` the weights.
    Raises ValueError for an entry the batched env cannot equal (it runs no per-env wrappers).
    """
    kwargs: dict[str, Any] = {}
    for name, arguments in entries(spec):
        if name not in WRAPPERS:
            raise ValueError(f"env_wrapper {name}: the batched env equals only {', '.join(WRAPPERS)}; "
                             f"use --vec-env dummy or subproc for other wrappers")
        kwargs.update(arguments)
    return kwargs


def wrapper_class(spec: Any):
    """A callable env -> wrapped env for the dummy and subproc VecEnvs, as RL Zoo builds from env_wrapper; each
    class is imported only from the packages a config may name (:data:`segway_gym.sim.validation.IMPORTABLE`)."""
    pairs = entries(spec)
    if not pairs:
        return None
    steps = [(importable_class(name, "env_wrapper"), dict(arguments)) for name, arguments in pairs]

    def wrap(env):
        for cls, arguments in steps:
            env = cls(env, **arguments)
        return env

    return wrap
