"""The deterministic actor of an SB3 model as arrays: :func:`from_sb3` reads it into an :class:`ExportedPolicy`.

Everything between the raw observation and the torque command goes in: the
VecNormalize statistics (or a ``ScaledObservation`` scale), the actor's layers,
and what ``model.predict(obs, deterministic=True)`` does after the network (SAC's
tanh squash and rescale, TD3's rescale, PPO's and A2C's clip). The result equals
``predict`` to float32 precision (the tests hold it to 1e-5). The exports write it
(:mod:`segway_gym.rl.export`); :class:`segway_gym.rl.models.SB3Policy` acts through it.
"""

from __future__ import annotations

import numpy as np

from segway_gym.export import ExportedPolicy, ExportError
from segway_gym.rl.algorithms import actor_columns, is_recurrent


def _layers(module, where: str) -> list[tuple]:
    """The ops of a torch module made of Linear layers and elementwise activations, in order."""
    from torch import nn

    if isinstance(module, nn.Sequential):
        return [layer for child in module for layer in _layers(child, where)]
    if isinstance(module, nn.Linear):
        bias = None if module.bias is None else module.bias.detach().cpu().numpy()
        return [("linear", module.weight.detach().cpu().numpy(), bias)]
    if isinstance(module, (nn.Identity, nn.Flatten)):
        return []
    if isinstance(module, nn.Tanh):
        return [("tanh",)]
    if isinstance(module, nn.ReLU):
        return [("relu",)]
    if isinstance(module, nn.LeakyReLU):
        return [("leaky_relu", module.negative_slope)]
    if isinstance(module, nn.Hardtanh):  # ReLU6 too, with its own bounds
        return [("hardtanh", module.min_val, module.max_val)]
    if isinstance(module, nn.Softsign):
        return [("softsign",)]
    raise ExportError(f"{where}: {type(module).__name__} cannot be exported (supported: Linear, Tanh, ReLU, "
                      f"LeakyReLU, Hardtanh, Softsign, Identity)")


def _lstm_layers(lstm) -> list[tuple]:
    """A torch LSTM's layers as ``lstm`` ops, one per layer (torch stacks them: each layer reads the one below)."""
    if lstm.bidirectional or getattr(lstm, "proj_size", 0) or not lstm.bias:
        raise ExportError("only a unidirectional LSTM with biases and no projection can be exported")
    layers = []
    for k in range(lstm.num_layers):
        weights = [getattr(lstm, f"{name}_l{k}").detach().cpu().numpy() for name in
                   ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
        layers.append(("lstm", weights[0], weights[1], weights[2] + weights[3]))
    return layers


def _feature_scale(extractor, size: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The per-component divisor of the actor's features extractor (1 for SB3's FlattenExtractor), and the
    matrix of a linear one (ErrorObservation; else None), which the first layer absorbs."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from segway_gym.rl.asymmetric import LeadingColumns
    from segway_gym.rl.symmetric import ErrorObservation, ScaledObservation

    if isinstance(extractor, (FlattenExtractor, LeadingColumns)):
        return np.ones(size), None
    if isinstance(extractor, ScaledObservation):
        return extractor.scale.detach().cpu().numpy().astype(np.float64), None
    if isinstance(extractor, ErrorObservation):
        return np.ones(size), extractor.matrix.detach().cpu().numpy().astype(np.float64)
    raise ExportError(f"features extractor {type(extractor).__name__} cannot be exported "
                      f"(supported: FlattenExtractor, ScaledObservation, ErrorObservation)")


def _actor(policy) -> tuple[object, list[tuple], str]:
    """(features extractor, layers, post-processing) of an SB3 policy's deterministic action."""
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        SquashedDiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    def squashes(distribution) -> bool:
        if isinstance(distribution, SquashedDiagGaussianDistribution):
            return True
        if isinstance(distribution, StateDependentNoiseDistribution):
            return distribution.bijector is not None
        if isinstance(distribution, DiagGaussianDistribution):
            return False
        raise ExportError(f"action distribution {type(distribution).__name__} cannot be exported (a Box action "
                          f"space is needed)")

    if is_recurrent(policy):  # RecurrentPPO: the actor's LSTM, then PPO's actor
        layers = _lstm_layers(policy.lstm_actor)
        layers += _layers(policy.mlp_extractor.policy_net, "mlp_extractor.policy_net")
        layers += _layers(policy.action_net, "action_net")
        extractor = policy.pi_features_extractor
        tanh = squashes(policy.action_dist)
    elif isinstance(policy, ActorCriticPolicy):  # PPO, A2C
        layers = _layers(policy.mlp_extractor.policy_net, "mlp_extractor.policy_net")
        layers += _layers(policy.action_net, "action_net")
        extractor = policy.pi_features_extractor
        tanh = squashes(policy.action_dist)
    elif isinstance(policy, SACPolicy):
        actor = policy.actor
        layers = _layers(actor.latent_pi, "actor.latent_pi") + _layers(actor.mu, "actor.mu")
        extractor, tanh = actor.features_extractor, squashes(actor.action_dist)
    elif isinstance(policy, TD3Policy):
        layers = _layers(policy.actor.mu, "actor.mu")  # ends with its own tanh
        extractor, tanh = policy.actor.features_extractor, False
    else:
        raise ExportError(f"policy {type(policy).__name__} cannot be exported (PPO, A2C, SAC, TD3 and RecurrentPPO "
                          f"policies can)")
    if tanh and not policy.squash_output:
        raise ExportError("a tanh-squashed distribution without squash_output is not SB3's convention")
    return extractor, layers, "tanh_rescale" if tanh else ("rescale" if policy.squash_output else "clip")


def from_sb3(model, vecnormalize=None, frame_stack: int = 1, **metadata) -> ExportedPolicy:
    """The deterministic policy of an SB3 ``model`` or policy (with its VecNormalize statistics, if it used them:
    a VecNormalize, or the arrays of :class:`segway_gym.rl.normalization.Normalization`). A policy trained on
    ``frame_stack`` stacked observations exports as a function of the stacked input (the statistics, of one
    observation, repeated for each), and says so in its metadata (:mod:`segway_gym.export.history`)."""
    from gymnasium import spaces

    policy = getattr(model, "policy", model)
    if not isinstance(policy.action_space, spaces.Box) or not isinstance(policy.observation_space, spaces.Box):
        raise ExportError("only Box observation and action spaces can be exported")
    size = actor_columns(policy)  # an asymmetric critic's actor reads only the leading columns: the sensors
    extractor, layers, post = _actor(policy)
    scale, matrix = _feature_scale(extractor, size)
    if matrix is not None:
        if not layers or layers[0][0] != "linear":
            raise ExportError("a linear features extractor needs a first Linear layer to fold into")
        layers[0] = ("linear", layers[0][1] @ matrix, layers[0][2])  # W·(M·obs) = (W·M)·obs
    offset, clip = np.zeros(size), None
    if vecnormalize is not None and vecnormalize.norm_obs:
        if matrix is not None:
            raise ExportError("VecNormalize before an ErrorObservation extractor cannot be exported")
        if not np.all(scale == 1.0) and vecnormalize.clip_obs is not None:
            raise ExportError("VecNormalize's clipping before a ScaledObservation extractor cannot be exported")
        offset = np.tile(np.asarray(vecnormalize.obs_rms.mean, dtype=np.float64), frame_stack)[:size]
        scale = scale * np.tile(np.sqrt(np.asarray(vecnormalize.obs_rms.var, dtype=np.float64)
                                        + vecnormalize.epsilon), frame_stack)[:size]
        clip = float(vecnormalize.clip_obs)
    if frame_stack > 1:
        metadata["frame_stack"] = int(frame_stack)
    space = policy.action_space
    return ExportedPolicy.from_layers(layers, offset=offset, scale=scale, clip=clip, postprocess=post,
                                      low=space.low.astype(np.float64), high=space.high.astype(np.float64),
                                      policy=type(policy).__name__, **metadata)
