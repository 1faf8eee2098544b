"""The SB3 algorithms segway-gym trains and loads, by the names its files and command lines use."""

from __future__ import annotations

from segway_gym.errors import PolicyError

ALGORITHMS = ("ppo", "sac", "td3", "a2c", "ppo_lstm")
"""SB3's PPO (as :class:`~segway_gym.rl.parallel.BatchPPO`, its rollout made for large batches), SAC, TD3 and A2C,
and sb3-contrib's RecurrentPPO as ``ppo_lstm`` (RL Baselines3 Zoo's name)."""
RECURRENT = ("ppo_lstm",)
"""The algorithms whose policies keep a state (an LSTM's) from step to step."""


def algorithm_class(algo: str):
    """The SB3 class of ``algo`` (case-insensitive); PolicyError naming the known ones otherwise."""
    if not isinstance(algo, str) or algo.lower() not in ALGORITHMS:
        raise PolicyError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGORITHMS)}")
    if algo.lower() == "ppo_lstm":
        try:
            from sb3_contrib import RecurrentPPO
        except ImportError:
            raise PolicyError('ppo_lstm needs sb3-contrib: pip install "segway-gym[train]"') from None
        return RecurrentPPO
    if algo.lower() == "ppo":
        from segway_gym.rl.parallel import BatchPPO

        return BatchPPO
    import stable_baselines3

    return getattr(stable_baselines3, algo.upper())


def is_recurrent(policy) -> bool:
    """Whether an SB3 policy keeps a state between steps (sb3-contrib's recurrent policies)."""
    return hasattr(policy, "lstm_actor")


def actor_columns(policy) -> int:
    """How many leading columns of its observation a policy's actor reads: all, but for an asymmetric critic's
    policy (:mod:`segway_gym.rl.asymmetric`), whose observation also holds the true state."""
    return int(getattr(policy, "actor_observation_size", policy.observation_space.shape[0]))
