"""Mirror-symmetric actors for SB3: a(-s) = -a(s), the symmetry of the Segway itself.

The physics is odd under the mirror map (x, phi, x_dot, phi_dot, u) -> -(...), and
the reward is even, so the optimal policy is odd: it gives exactly zero torque at
the upright at rest. An ordinary MLP learns that only approximately; the bias it
keeps makes the Segway settle away from x = 0 (a ~0.3 action-unit bias is a
~0.1 m offset with a learned position gain), which is most of what separates a
trained agent's cost from LQR's. An MLP without biases and with an odd activation
is odd by construction, so these policies drop the actor's biases and refuse
activations that are not odd. The critic is left as it is.

Oddness holds in the coordinates the network sees: use it with raw observations
or with a normalisation that only scales (``VecNormalize`` also subtracts a running
mean, which moves the zero).

In a hyperparameter file: ``policy: MirrorMlpPolicy`` (PPO, A2C),
``MirrorSACPolicy`` (SAC) or ``MirrorTD3Policy`` (TD3). SAC and TD3 default to
ReLU, which is not odd: set ``policy_kwargs: {activation_fn: tanh}``.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.sac.policies import Actor, SACPolicy
from stable_baselines3.td3.policies import Actor as TD3Actor
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from segway_gym.envs.core.commands import STATE_COLUMNS


class ScaledObservation(BaseFeaturesExtractor):
    """Divides each observation component by a fixed scale: normalisation that keeps the zero.

    ``policy_kwargs: {features_extractor_class: ScaledObservation,
    features_extractor_kwargs: {scale: [0.1, 0.05, 0.2, 0.3]}}`` brings a balancing
    Segway's small states (m, rad, m/s, rad/s) to order one, as VecNormalize would,
    without the running mean that breaks the mirror symmetry.
    """

    def __init__(self, observation_space, scale):
        super().__init__(observation_space, features_dim=int(observation_space.shape[0]))
        scale = torch.as_tensor(scale, dtype=torch.float32).reshape(-1)
        if scale.shape != (self.features_dim,) or not bool(torch.all(scale > 0)):
            raise ValueError(f"scale must be {self.features_dim} positive numbers, got {scale.tolist()}")
        self.register_buffer("scale", scale)

    def forward(self, observations):
        return observations.flatten(1) / self.scale


class ErrorObservation(BaseFeaturesExtractor):
    """A tracking task's observation in error coordinates: a fixed linear map, so odd, whose zero is the held
    command.

    It subtracts the command (observation column 4) from the state column it is a reference for (x for
    ``command="position"``, x_dot for ``"velocity"``), divides the state by ``scale`` (as
    :class:`ScaledObservation`) and drops the command column; observed actions pass through. The model is
    invariant under a shift of x and of x_dot, so nothing else about the command matters to a policy,
    and at a held command (upright at the target, or at the speed) the features are all zero: the odd
    actor's torque there is exactly zero, as LQR's on the error is.

    ``policy_kwargs: {features_extractor_class: ErrorObservation, features_extractor_kwargs:
    {command: position, scale: [1.0, 1.0, 1.0, 1.0]}}``
    """

    def __init__(self, observation_space, command: str, scale=(1.0, 1.0, 1.0, 1.0)):
        size = int(observation_space.shape[0])
        super().__init__(observation_space, features_dim=size - 1)
        if command not in STATE_COLUMNS:
            raise ValueError(f"command must be one of {tuple(STATE_COLUMNS)}, got {command!r}")
        if size < 5:
            raise ValueError(f"ErrorObservation needs the command in observation column 4, got {size} columns")
        scale = torch.as_tensor(scale, dtype=torch.float32).reshape(-1)
        if scale.shape != (4,) or not bool(torch.all(scale > 0)):
            raise ValueError(f"scale must be 4 positive numbers, got {scale.tolist()}")
        matrix = torch.zeros(size - 1, size)
        for k in range(4):
            matrix[k, k] = 1.0 / scale[k]
        column = STATE_COLUMNS[command]
        matrix[column, 4] = -1.0 / scale[column]
        for k in range(4, size - 1):
            matrix[k, k + 1] = 1.0  # the observed actions
        self.register_buffer("matrix", matrix)

    def forward(self, observations):
        return observations.flatten(1) @ self.matrix.T


ODD_ACTIVATIONS = (nn.Tanh, nn.Identity, nn.Hardtanh, nn.Softsign, nn.Tanhshrink)


def strip_biases(module: nn.Module) -> None:
    """Remove the bias of every Linear layer in ``module`` (before an optimizer is built)."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            layer.register_parameter("bias", None)


def named_extractor(kwargs: dict) -> dict:
    """``kwargs`` with a ``features_extractor_class`` given by its name (``'ErrorObservation'``) as the class:
    RL Baselines3 Zoo evaluates ``policy_kwargs`` strings where only its own names (``nn``, ``th``) exist, so a
    hyperparameter file names this package's extractors as strings, which the mirror policies resolve."""
    name = kwargs.get("features_extractor_class")
    if isinstance(name, str):
        if name not in FEATURES_EXTRACTORS:
            raise ValueError(f"features_extractor_class {name!r}: one of {', '.join(FEATURES_EXTRACTORS)}")
        kwargs = {**kwargs, "features_extractor_class": FEATURES_EXTRACTORS[name]}
    return kwargs


def check_odd(activation_fn) -> None:
    if not (isinstance(activation_fn, type) and issubclass(activation_fn, ODD_ACTIVATIONS)):
        names = ", ".join(cls.__name__ for cls in ODD_ACTIVATIONS)
        raise ValueError(f"activation_fn must be odd for a mirror-symmetric actor ({names}), got {activation_fn!r}")


class MirrorActorCriticPolicy(ActorCriticPolicy):
    """PPO/A2C ``MlpPolicy`` whose action mean is odd in the observation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **named_extractor(kwargs))

    def _build(self, lr_schedule) -> None:
        check_odd(self.activation_fn)
        super()._build(lr_schedule)
        strip_biases(self.mlp_extractor.policy_net)
        strip_biases(self.action_net)
        # The optimizer was built over the removed biases; build it again over what is left.
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)


class MirrorSACPolicy(SACPolicy):
    """SAC ``MlpPolicy`` whose actor mean (before the tanh squash) is odd in the observation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **named_extractor(kwargs))

    def make_actor(self, features_extractor=None) -> Actor:
        check_odd(self.actor_kwargs["activation_fn"])
        actor = super().make_actor(features_extractor)
        strip_biases(actor.latent_pi)
        strip_biases(actor.mu)
        return actor


class ScaledMirrorSACPolicy(MirrorSACPolicy):
    """:class:`MirrorSACPolicy` that reads its observations through :class:`ScaledObservation` by default.

    ``features_extractor_kwargs=dict(scale=[...])`` sets the scale (a file can also name the extractor as a
    string: :func:`named_extractor`).
    """

    def __init__(self, *args, features_extractor_class=ScaledObservation, **kwargs):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class MirrorTD3Policy(TD3Policy):
    """TD3 ``MlpPolicy`` whose actor (tanh-squashed) is odd in the observation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **named_extractor(kwargs))

    def make_actor(self, features_extractor=None) -> TD3Actor:
        check_odd(self.actor_kwargs["activation_fn"])
        actor = super().make_actor(features_extractor)
        strip_biases(actor.mu)
        return actor


POLICIES = {
    "MirrorMlpPolicy": (MirrorActorCriticPolicy, ("ppo", "a2c")),
    "MirrorSACPolicy": (MirrorSACPolicy, ("sac",)),
    "ScaledMirrorSACPolicy": (ScaledMirrorSACPolicy, ("sac",)),
    "MirrorTD3Policy": (MirrorTD3Policy, ("td3",)),
}
"""Policy names a hyperparameter file may use, with the algorithms each serves."""
MIRROR_POLICIES = (MirrorActorCriticPolicy, MirrorSACPolicy, MirrorTD3Policy)
"""The odd actors' classes: each needs raw observations (or a normalisation that only scales)."""
FEATURES_EXTRACTORS = {"ScaledObservation": ScaledObservation, "ErrorObservation": ErrorObservation,
                       "FlattenExtractor": FlattenExtractor}
"""Features extractors a hyperparameter file may name."""
