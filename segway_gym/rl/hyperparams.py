"""Hyperparameters as data: the YAML files keyed by env id, and their checks before anything runs.

The packaged files are RL Baselines3 Zoo's own format, so that RL Zoo and
train.py read the very same files::

    Segway-v0:
      n_timesteps: 2.0e+5
      n_envs: 8
      policy: segway_gym.rl.symmetric.MirrorActorCriticPolicy   # an SB3 alias, or a class by dotted path
      normalize: false             # true, or VecNormalize's arguments as a mapping or "dict(...)"
      learning_rate: lin_1.0e-3    # lin_X: linear decay from X to 0
      policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"   # RL Zoo's form, or a mapping
      env_wrapper:                 # training-only shaping (segway_gym.envs.wrappers)
        - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
    train.py:                      # train.py's own settings, which RL Zoo does not read
      Segway-v0:
        eval_freq: 10000

RL Zoo ``eval``s its string forms; train.py parses them instead
(:func:`parse_python_dict`: keyword literals, nested ``dict(...)``, and
``nn.X`` for torch.nn classes). The keys of :data:`SCRIPT_KEYS` are train.py's
own; every other key is passed to the SB3 algorithm's constructor, after the
checks here have refused what SB3 would only refuse with a traceback.
"""

from __future__ import annotations

import ast
import inspect
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from segway_gym.errors import ConfigError
from segway_gym.rl.algorithms import ALGORITHMS, RECURRENT, algorithm_class
from segway_gym.sim.validation import importable_class

HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "hyperparams"
SCRIPT_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "eval_freq", "eval_episodes", "checkpoint_freq",
               "eval_roa", "eval_conditions", "eval_condition_episodes", "train_env_kwargs", "curriculum",
               "env_wrapper", "env_kwargs", "noise_type", "noise_std", "frame_stack", "observation_filter",
               "lqg_residual")
SCRIPT_SECTION = "train.py"
"""The top-level key of a hyperparameter file that holds train.py's own settings (RL Zoo reads only env ids)."""
TRAIN_PY_KEYS = ("eval_freq", "eval_episodes", "checkpoint_freq", "eval_roa", "eval_conditions",
                 "eval_condition_episodes", "train_env_kwargs", "curriculum", "observation_filter", "lqg_residual")
"""The keys of :data:`SCRIPT_KEYS` that RL Zoo does not know: a file RL Zoo reads keeps them in its train.py
section."""
SEARCH_SECTION = "search"
"""The top-level key that holds tune.py's search spaces, keyed by env id (segway_gym.rl.tuning)."""
SECTIONS = (SCRIPT_SECTION, SEARCH_SECTION)
UNSUPPORTED_ZOO_KEYS = ("callback", "vec_env_wrapper", "monitor_kwargs")
OBSERVATION_FILTERS = ("kalman",)
"""What ``observation_filter`` may name: ``kalman``, the policy acts on a steady-state Kalman filter's estimate of the
state instead of the raw readings (:class:`segway_gym.control.planar.estimation.FilteredPolicy`; planar tasks)."""
FRAME_STACK_MAX = 64
"""The most observations ``frame_stack`` may stack (RL Zoo's key: SB3's VecFrameStack over the training env)."""
DEFAULTS = {"policy": "MlpPolicy", "n_timesteps": 100_000, "n_envs": 1, "eval_freq": 10_000, "eval_episodes": 20,
            "checkpoint_freq": 50_000}
"""train.py's own settings where a hyperparameter file leaves them out."""
CONDITION_EPISODES = 50
"""Episodes per condition of ``eval_conditions`` unless ``eval_condition_episodes`` says otherwise: success
rates near LQR's 32-94% on the hard conditions need more than the 20 nominal evaluation episodes."""
POSITIVE_INTS = ("n_timesteps", "n_envs", "eval_freq", "eval_episodes", "eval_condition_episodes", "checkpoint_freq",
                 "n_steps", "batch_size", "n_epochs", "buffer_size", "learning_starts", "gradient_steps",
                 "policy_delay", "frame_stack")
SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}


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
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: not valid YAML ({error})".replace("\n", " ")) from None


def load_hyperparams(algo: str, env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The hyperparameters of ``algo`` for ``env_id`` from ``path`` (default: the packaged file)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGORITHMS)}")
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    data = read_yaml(path, "hyperparameter file")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping keyed by env id")
    if env_id not in data or env_id in SECTIONS:
        env_ids = [str(key) for key in data if key not in SECTIONS]
        raise ConfigError(f"{path}: has no hyperparameters for {env_id!r} (it has {', '.join(env_ids)})")
    if not isinstance(data[env_id], dict):
        raise ConfigError(f"{path}: the hyperparameters for {env_id!r} must be a mapping, "
                          f"got {type(data[env_id]).__name__} {data[env_id]!r}")
    own = data.get(SCRIPT_SECTION) or {}
    own = own.get(env_id) if isinstance(own, dict) else None
    if own is not None and not isinstance(own, dict):
        raise ConfigError(f"{path}: {SCRIPT_SECTION}: {env_id}: must be a mapping of train.py settings, got {own!r}")
    return {**data[env_id], **(own or {})}


def parse_python_dict(text: str, key: str) -> dict:
    """RL Zoo's ``"dict(a=1, b=[2, 3], c=nn.Tanh)"`` as a dict, without eval: keyword arguments whose values are
    literals, nested ``dict(...)``, lists, or dotted names such as ``nn.Tanh`` (kept as their text, and resolved
    where a class is expected, so the parsed form is plain data that a run's config.yml can hold)."""
    try:
        tree = ast.parse(text.strip(), mode="eval").body
        return _python_value(tree, key)
    except (SyntaxError, ValueError) as error:
        raise ConfigError(f"{key} {text!r}: not a dict(...) of literals ({error})") from None


def _python_value(node, key):
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        if any(keyword.arg is None for keyword in node.keywords):
            raise ValueError("no **unpacking")
        return {keyword.arg: _python_value(keyword.value, key) for keyword in node.keywords}
    if isinstance(node, ast.Dict):
        return {ast.literal_eval(k): _python_value(v, key) for k, v in zip(node.keys, node.values, strict=True)}
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_python_value(item, key) for item in node.elts]
    if isinstance(node, (ast.Attribute, ast.Name)):
        parts = []
        while isinstance(node, ast.Attribute):
            parts.append(node.attr)
            node = node.value
        if not isinstance(node, ast.Name):
            raise ValueError("only dotted names")
        if node.id in ("True", "False", "None"):
            return ast.literal_eval(node.id)
        return ".".join([node.id, *reversed(parts)])
    return ast.literal_eval(node)


def torch_class(reference: str, key: str):
    """A torch.nn class from ``nn.X``, ``th.nn.X`` or ``torch.nn.X`` (RL Zoo's names), or a short name (tanh)."""
    import torch

    name = str(reference)
    if name.lower() in ACTIVATIONS:
        return getattr(torch.nn, ACTIVATIONS[name.lower()])
    for prefix in ("nn.", "th.nn.", "torch.nn."):
        if name.startswith(prefix) and hasattr(torch.nn, name[len(prefix):]):
            return getattr(torch.nn, name[len(prefix):])
    raise ConfigError(f"{key} {name!r}: expected one of {', '.join(ACTIVATIONS)} or nn.<Module>")


def dotted_class(name: str, key: str):
    """A class by its dotted path (RL Zoo's convention for custom policies, extractors and wrappers), from the
    packages a config may name (:data:`segway_gym.sim.validation.IMPORTABLE`; nothing else is imported)."""
    try:
        return importable_class(name, key)
    except ValueError as error:
        raise ConfigError(str(error)) from None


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
    hp = {**DEFAULTS, **({"policy": "MlpLstmPolicy"} if algo in RECURRENT else {}), **hyperparams}
    for key in UNSUPPORTED_ZOO_KEYS:
        if key in hp:
            raise ConfigError(f"{key}: an RL Zoo setting that train.py does not support; use rl_zoo3.train for it")
    for key in ("policy_kwargs", "normalize", "replay_buffer_kwargs"):
        if isinstance(hp.get(key), str):
            hp[key] = parse_python_dict(hp[key], key)
    for key in POSITIVE_INTS:
        if key in hp:
            hp[key] = positive_int(key, hp[key])
    for key in SCHEDULES:
        if key in hp:
            schedule(key, hp[key])
    if hp.get("frame_stack", 1) > FRAME_STACK_MAX:
        raise ConfigError(f"frame_stack must be at most {FRAME_STACK_MAX}, got {hp['frame_stack']}")
    if hp.get("observation_filter") is not None and hp["observation_filter"] not in OBSERVATION_FILTERS:
        raise ConfigError(f"observation_filter must be one of {', '.join(OBSERVATION_FILTERS)} (or left out), "
                          f"got {hp['observation_filter']!r}")
    if hp.get("lqg_residual") is not None:
        from segway_gym.control.planar.estimation import check_residual_scale

        if hp.get("observation_filter") != "kalman":
            raise ConfigError("lqg_residual needs observation_filter: kalman (the residual acts on lqg's estimate)")
        try:
            hp["lqg_residual"] = check_residual_scale(hp["lqg_residual"])
        except ValueError as error:
            raise ConfigError(str(error)) from None
    if not isinstance(hp.get("eval_roa", False), bool):
        raise ConfigError(f"eval_roa must be true or false, got {hp['eval_roa']!r}")
    if hp.get("eval_conditions") is not None:
        from segway_gym.control.planar.suite import conditions_named

        try:
            conditions_named(hp["eval_conditions"])
        except ValueError as error:
            raise ConfigError(str(error)) from None
    for key in ("policy_kwargs", "train_env_kwargs", "env_kwargs"):
        if hp.get(key) is not None and not isinstance(hp[key], dict):
            raise ConfigError(f"{key} must be a mapping of arguments, got {hp[key]!r}")
    if "env_wrapper" in hp:  # every entry well-formed and an importable wrapper (the batched env's check: config)
        from segway_gym.envs.wrappers import wrapper_class

        try:
            wrapper_class(hp["env_wrapper"])
        except ValueError as error:
            raise ConfigError(str(error)) from None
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
    kwargs = {k: v for k, v in hyperparams.items() if k not in SCRIPT_KEYS}
    for key in SCHEDULES:
        if key in kwargs:
            kwargs[key] = schedule(key, kwargs[key])
    policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = torch_class(policy_kwargs["activation_fn"], "policy_kwargs.activation_fn")
    if "features_extractor_class" in policy_kwargs:
        from segway_gym.rl.symmetric import FEATURES_EXTRACTORS

        name = policy_kwargs["features_extractor_class"]
        if name in FEATURES_EXTRACTORS:
            policy_kwargs["features_extractor_class"] = FEATURES_EXTRACTORS[name]
        else:
            policy_kwargs["features_extractor_class"] = dotted_class(name, "policy_kwargs.features_extractor_class")
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    if "train_freq" in kwargs and isinstance(kwargs["train_freq"], list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    if "action_noise" in kwargs:
        kwargs["action_noise"] = _action_noise(kwargs["action_noise"])
    if "noise_type" in hyperparams:  # RL Zoo's spelling of the same
        kwargs["action_noise"] = _action_noise(f"{hyperparams['noise_type']}_{hyperparams.get('noise_std', 0.1)}")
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
    """The ``policy`` a hyperparameter file names: one of SB3's MLP policies for ``algo``, a mirror one by its
    short name, or a policy class by its dotted path (as RL Zoo takes it)."""
    from stable_baselines3.common.policies import BasePolicy

    from segway_gym.rl import asymmetric, symmetric

    POLICIES = {**symmetric.POLICIES, **asymmetric.POLICIES}  # noqa: N806 -- the two modules' tables, as one

    by_path = {f"{cls.__module__}.{cls.__qualname__}": short for short, (cls, _) in POLICIES.items()}
    if name in by_path:
        name = by_path[name]
    elif "." in name:
        policy_class = dotted_class(name, "policy")
        if not (isinstance(policy_class, type) and issubclass(policy_class, BasePolicy)):
            raise ConfigError(f"policy {name!r} is not an SB3 policy class")
        return policy_class
    if name in POLICIES:
        policy_class, algos = POLICIES[name]
        if algo not in algos:
            raise ConfigError(f"policy {name!r} serves {', '.join(algos)}, not {algo}")
        norm_obs = normalize.get("norm_obs", True) if isinstance(normalize, dict) else bool(normalize)
        if norm_obs and issubclass(policy_class, symmetric.MIRROR_POLICIES):
            raise ConfigError(f"policy {name!r} needs raw observations (VecNormalize's running mean moves the "
                              f"zero it is symmetric about): set normalize: false or {{norm_obs: false}}")
        return policy_class
    # The Segway's observations are vectors: SB3's image and dict policies cannot take them.
    vector = "MlpLstmPolicy" if algo in RECURRENT else "MlpPolicy"
    aliases = {alias for alias in algorithm_class(algo).policy_aliases if alias == vector}
    if name not in aliases:
        known = sorted(aliases | {n for n, (_, algos) in POLICIES.items() if algo in algos})
        raise ConfigError(f"policy {name!r}: {algo.upper()} on a Segway env takes one of {', '.join(known)}")
    return name
