"""Hyperparameters as data: the YAML files keyed by env id, and their checks before anything runs.

Hyperparameter files are YAML keyed by env id, as in RL Baselines3 Zoo::

    Segway-v0:
      n_timesteps: 2.0e+5
      n_envs: 16
      policy: MlpPolicy
      normalize: true              # or a mapping of VecNormalize arguments
      learning_rate: lin_3.0e-4    # lin_X: linear decay from X to 0
      policy_kwargs:               # a mapping (no eval of strings)
        net_arch: [64, 64]
        activation_fn: tanh

The keys of :data:`SCRIPT_KEYS` are train.py's own; every other key is passed to
the SB3 algorithm's constructor, after the checks here have refused what SB3
would only refuse with a traceback.
"""

from __future__ import annotations

import inspect
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from segway_gym.rl.models import ALGORITHMS, algorithm_class

HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "hyperparams"
SCRIPT_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "eval_freq", "eval_episodes", "checkpoint_freq",
               "train_env_kwargs")
DEFAULTS = {"policy": "MlpPolicy", "n_timesteps": 100_000, "n_envs": 1, "eval_freq": 10_000, "eval_episodes": 20,
            "checkpoint_freq": 50_000}
"""train.py's own settings where a hyperparameter file leaves them out."""
POSITIVE_INTS = ("n_timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq", "n_steps", "batch_size",
                 "n_epochs", "buffer_size", "learning_starts", "gradient_steps", "policy_delay")
SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}


class ConfigError(ValueError):
    """A bad hyperparameter file, setting or run folder; the message is one line for the user."""


def read_yaml(path: Path, what: str) -> Any:
    """A YAML file's content, or a one-line ConfigError naming the file and what is wrong with it."""
    path = Path(path)
    try:
        with open(path) as handle:
            return yaml.safe_load(handle)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a {what}") from None
    except OSError as error:
        raise ConfigError(f"{path}: cannot read the {what} ({error.strerror or error})") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML ({error})".replace("\n", " ")) from None


def load_hyperparams(algo: str, env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The hyperparameters of ``algo`` for ``env_id`` from ``path`` (default: the packaged file)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGORITHMS)}")
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    data = read_yaml(path, "hyperparameter file")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping keyed by env id")
    if env_id not in data:
        raise ConfigError(f"{path}: has no hyperparameters for {env_id!r} (it has {', '.join(map(str, data))})")
    if not isinstance(data[env_id], dict):
        raise ConfigError(f"{path}: the hyperparameters for {env_id!r} must be a mapping, "
                          f"got {type(data[env_id]).__name__} {data[env_id]!r}")
    return dict(data[env_id])


def parse_overrides(items: list[str], what: str = "--set") -> dict[str, Any]:
    """``key:value`` pairs (values as YAML), as RL Zoo's --env-kwargs; train.py's --set too. Later wins."""
    result = {}
    for item in items:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise ConfigError(f"{what}: expected key:value, got {item!r}")
        try:
            result[key] = yaml.safe_load(value)
        except yaml.YAMLError as error:
            raise ConfigError(f"{what} {item!r}: the value is not valid YAML ({error})".replace("\n", " ")) from None
    return result


def complete(hyperparams: dict[str, Any], algo: str) -> dict[str, Any]:
    """The hyperparameters with train.py's defaults filled in and every value checked (ConfigError)."""
    hp = {**DEFAULTS, **hyperparams}
    for key in POSITIVE_INTS:
        if key in hp:
            hp[key] = positive_int(key, hp[key])
    for key in SCHEDULES:
        if key in hp:
            schedule(key, hp[key])
    for key in ("policy_kwargs", "train_env_kwargs"):
        if hp.get(key) is not None and not isinstance(hp[key], dict):
            raise ConfigError(f"{key} must be a mapping of arguments, got {hp[key]!r}")
    normalize = hp.get("normalize", False)
    if not isinstance(normalize, (bool, dict)):
        raise ConfigError(f"normalize must be true, false or a mapping of VecNormalize arguments, got {normalize!r}")
    if not isinstance(hp["policy"], str):
        raise ConfigError(f"policy must be a policy name, got {hp['policy']!r}")
    resolve_policy(hp["policy"], algo, normalize)
    return hp


def positive_int(key: str, value) -> int:
    """``value`` as a positive int: 2.0e+5 is fine, 'abc', 0 and 1.5 are not."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value != int(value) or value < 1:
        raise ConfigError(f"{key} must be a positive integer, got {value!r}")
    return int(value)


def schedule(key: str, value):
    """A learning rate or clip range: a positive number, or lin_<number> (linear decay from it to 0)."""
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            initial = float(value[4:])
        except ValueError:
            raise ConfigError(f"{key} {value!r}: expected lin_<number>") from None
        return _Linear(initial)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{key} must be a positive number or lin_<number>, got {value!r}")
    return value


class _Linear:
    """progress_remaining × initial: SB3's progress goes from 1 to 0 (a class, so that models pickle)."""

    def __init__(self, initial: float):
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


def algorithm_kwargs(hyperparams: dict[str, Any], algo: str) -> dict[str, Any]:
    """Constructor arguments for SB3 from the checked hyperparameters (schedules and policy_kwargs built)."""
    import torch

    kwargs = {k: v for k, v in hyperparams.items() if k not in SCRIPT_KEYS}
    for key in SCHEDULES:
        if key in kwargs:
            kwargs[key] = schedule(key, kwargs[key])
    policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
    if "activation_fn" in policy_kwargs:
        name = str(policy_kwargs["activation_fn"]).lower()
        if name not in ACTIVATIONS:
            raise ConfigError(f"policy_kwargs.activation_fn {name!r}: use one of {', '.join(ACTIVATIONS)}")
        policy_kwargs["activation_fn"] = getattr(torch.nn, ACTIVATIONS[name])
    if "features_extractor_class" in policy_kwargs:
        from segway_gym.rl.symmetric import FEATURES_EXTRACTORS

        name = policy_kwargs["features_extractor_class"]
        if name not in FEATURES_EXTRACTORS:
            raise ConfigError(f"policy_kwargs.features_extractor_class {name!r}: use one of "
                              f"{', '.join(FEATURES_EXTRACTORS)}")
        policy_kwargs["features_extractor_class"] = FEATURES_EXTRACTORS[name]
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    if "train_freq" in kwargs and isinstance(kwargs["train_freq"], list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    if "action_noise" in kwargs:
        kwargs["action_noise"] = _action_noise(kwargs["action_noise"])
    accepted = set(inspect.signature(algorithm_class(algo).__init__).parameters)
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ConfigError(f"{algo.upper()} does not take hyperparameter(s) {', '.join(unknown)}")
    return kwargs


def _action_noise(spec):
    """``normal_0.1`` or ``ornstein-uhlenbeck_0.1`` (Zoo's noise_type + noise_std, as one string)."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    match = re.fullmatch(r"(normal|ornstein-uhlenbeck)_([0-9.eE+-]+)", str(spec))
    if not match:
        raise ConfigError(f"action_noise {spec!r}: expected normal_<std> or ornstein-uhlenbeck_<std>")
    kind, std = match.group(1), float(match.group(2))
    cls = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(1), sigma=std * np.ones(1))


def resolve_policy(name: str, algo: str, normalize) -> Any:
    """The ``policy`` a hyperparameter file names: one of SB3's MLP policies for ``algo``, or a mirror one."""
    from segway_gym.rl.symmetric import POLICIES

    if name in POLICIES:
        policy_class, algos = POLICIES[name]
        if algo not in algos:
            raise ConfigError(f"policy {name!r} serves {', '.join(algos)}, not {algo}")
        norm_obs = normalize.get("norm_obs", True) if isinstance(normalize, dict) else bool(normalize)
        if norm_obs:
            raise ConfigError(f"policy {name!r} needs raw observations (VecNormalize's running mean moves the "
                              f"zero it is symmetric about): set normalize: false or {{norm_obs: false}}")
        return policy_class
    # The Segway's observations are vectors: SB3's image and dict policies cannot take them.
    aliases = {alias for alias in algorithm_class(algo).policy_aliases if alias == "MlpPolicy"}
    if name not in aliases:
        known = sorted(aliases | {n for n, (_, algos) in POLICIES.items() if algo in algos})
        raise ConfigError(f"policy {name!r}: {algo.upper()} on a Segway env takes one of {', '.join(known)}")
    return name
