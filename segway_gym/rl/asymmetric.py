"""An asymmetric actor-critic for PPO and A2C: the critic also sees the true state, the actor only the sensors.

In training, :class:`~segway_gym.rl.sb3.SegwaySB3VecEnv` with ``observe_state=True``
appends the env's true state (its ``state``: x, phi, x_dot, phi_dot on a track;
the 7-state on a floor) after each observation. The policies here read that
longer vector two ways: the actor only its first ``actor_observation_size``
columns, the sensors a real machine has, and the critic all of it, as MuJoCo
Playground's and Isaac Lab's privileged critics do. The value function then
needs no filter to judge a state, so its advantages are less noisy than the
readings; the actor still acts on what it can measure, so it exports and runs
as any other policy (the state columns are not even inputs of the export).

train.py builds the training env and fills ``actor_observation_size`` in for a
policy named ``AsymmetricMlpPolicy`` or ``AsymmetricMirrorMlpPolicy`` (the
mirror-symmetric actor of :mod:`segway_gym.rl.symmetric`); the evaluations,
``--resume``, the loader and the export read the run's own sensors alike.
Without ``actor_observation_size`` (RL Baselines3 Zoo, which knows nothing of
the state columns) the policy is an ordinary one: actor and critic read the same.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, MlpExtractor

from segway_gym.rl.symmetric import MirrorActorCriticPolicy


class LeadingColumns(BaseFeaturesExtractor):
    """The first ``size`` columns of a flat observation: what the actor reads of the sensors-and-state vector."""

    def __init__(self, observation_space, size: int):
        super().__init__(observation_space, features_dim=int(size))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations.flatten(1)[:, :self.features_dim]


class AsymmetricCritic:
    """The mixin of an actor that reads the leading ``actor_observation_size`` columns and a critic that reads all
    of them (separate features extractors; each net built for its own input)."""

    def __init__(self, observation_space, action_space, lr_schedule, *args, actor_observation_size=None, **kwargs):
        full = int(observation_space.shape[0])
        size = full if actor_observation_size is None else int(actor_observation_size)
        if not 1 <= size <= full:
            raise ValueError(f"actor_observation_size must be in [1, {full}] (the observation's size), got {size}")
        object.__setattr__(self, "actor_observation_size", size)  # before nn.Module's own attributes exist
        object.__setattr__(self, "_extractors_made", 0)
        super().__init__(observation_space, action_space, lr_schedule, *args,
                         **{**kwargs, "share_features_extractor": False})

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        # ActorCriticPolicy makes the actor's first, then (not sharing) the critic's.
        made = self._extractors_made
        object.__setattr__(self, "_extractors_made", made + 1)
        if made == 0:
            return LeadingColumns(self.observation_space, self.actor_observation_size)
        return FlattenExtractor(self.observation_space)

    def _build_mlp_extractor(self) -> None:
        critic_size = int(self.vf_features_extractor.features_dim)
        self.mlp_extractor = MlpExtractor(critic_size, net_arch=self.net_arch, activation_fn=self.activation_fn,
                                          device=self.device)
        actor = MlpExtractor(self.actor_observation_size, net_arch=self.net_arch, activation_fn=self.activation_fn,
                             device=self.device)
        self.mlp_extractor.policy_net = actor.policy_net

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "actor_observation_size": self.actor_observation_size}


class AsymmetricActorCriticPolicy(AsymmetricCritic, ActorCriticPolicy):
    """PPO/A2C's ``MlpPolicy`` with the asymmetric critic (``policy: AsymmetricMlpPolicy``)."""


class AsymmetricMirrorActorCriticPolicy(AsymmetricCritic, MirrorActorCriticPolicy):
    """:class:`~segway_gym.rl.symmetric.MirrorActorCriticPolicy`'s odd actor with the asymmetric critic
    (``policy: AsymmetricMirrorMlpPolicy``)."""


def is_asymmetric(policy_class) -> bool:
    """Whether a policy class (or a resolved ``policy`` of a hyperparameter file) is one of these."""
    return isinstance(policy_class, type) and issubclass(policy_class, AsymmetricCritic)


def state_size(env_id: str | None) -> int:
    """How many columns of true state ``observe_state`` appends for ``env_id`` (4 on a track, 7 on a floor)."""
    from segway_gym.envs.registration import family_of

    return len(family_of(env_id).state_names)


POLICIES = {
    "AsymmetricMlpPolicy": (AsymmetricActorCriticPolicy, ("ppo", "a2c")),
    "AsymmetricMirrorMlpPolicy": (AsymmetricMirrorActorCriticPolicy, ("ppo", "a2c")),
}
"""Policy names a hyperparameter file may use, with the algorithms each serves."""
