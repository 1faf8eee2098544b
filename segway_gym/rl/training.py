"""What train.py is made of: hyperparameters as data, env building, callbacks, atomic checkpoints.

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

Every other key is passed to the SB3 algorithm's constructor.
"""

from __future__ import annotations

import csv
import io
import os
import re
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from segway_gym.control import evaluation
from segway_gym.control.baselines import baseline
from segway_gym.rl import runs
from segway_gym.rl.models import ALGORITHMS, SB3Policy, algorithm_class

HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "hyperparams"
SCRIPT_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "eval_freq", "eval_episodes", "checkpoint_freq",
               "train_env_kwargs")
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}


class ConfigError(ValueError):
    """A bad hyperparameter file or setting; the message is one line for the user."""


def load_hyperparams(algo: str, env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The hyperparameters of ``algo`` for ``env_id`` from ``path`` (default: the packaged file)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGORITHMS)}")
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    try:
        with open(path) as handle:
            data = yaml.safe_load(handle)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such hyperparameter file") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML ({error})".replace("\n", " ")) from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping keyed by env id")
    if env_id not in data or not isinstance(data[env_id], dict):
        raise ConfigError(f"{path}: has no hyperparameters for {env_id!r} (it has {', '.join(map(str, data))})")
    return dict(data[env_id])


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``key:value`` pairs (values as YAML), as RL Zoo's --env-kwargs; train.py's --set too."""
    result = {}
    for item in items:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise ConfigError(f"expected key:value, got {item!r}")
        result[key] = yaml.safe_load(value)
    return result


def _schedule(value):
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            initial = float(value[4:])
        except ValueError:
            raise ConfigError(f"bad linear schedule {value!r}: expected lin_<number>") from None

        def linear(progress_remaining: float) -> float:
            return progress_remaining * initial

        return linear
    return value


def algorithm_kwargs(hyperparams: dict[str, Any], algo: str) -> dict[str, Any]:
    """Constructor arguments for SB3 from the resolved hyperparameters (schedules and policy_kwargs built)."""
    import torch

    kwargs = {k: v for k, v in hyperparams.items() if k not in SCRIPT_KEYS}
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key])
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
    signature_check(algo, kwargs)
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
    """The ``policy`` a hyperparameter file names: one of SB3's for ``algo``, or a mirror-symmetric one."""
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
    aliases = algorithm_class(algo).policy_aliases
    if name not in aliases:
        known = sorted(set(aliases) | {n for n, (_, algos) in POLICIES.items() if algo in algos})
        raise ConfigError(f"policy {name!r}: {algo.upper()} takes one of {', '.join(known)}")
    return name


def signature_check(algo: str, kwargs: dict[str, Any]) -> None:
    import inspect

    accepted = set(inspect.signature(algorithm_class(algo).__init__).parameters)
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ConfigError(f"{algo.upper()} does not take hyperparameter(s) {', '.join(unknown)}")


def make_vec_env(env_id: str, env_kwargs: dict, n_envs: int, seed: int, vec_env: str, run_dir: Path):
    """The training VecEnv with a monitor writing ``monitor/`` CSVs."""
    monitor_dir = run_dir / runs.MONITOR
    monitor_dir.mkdir(parents=True, exist_ok=True)
    try:
        return _make_vec_env(env_id, env_kwargs, n_envs, seed, vec_env, monitor_dir)
    except (TypeError, ValueError) as error:  # a bad env keyword argument, raised by the env itself
        raise ConfigError(f"env settings {env_kwargs}: {error}") from None


def _make_vec_env(env_id, env_kwargs, n_envs, seed, vec_env, monitor_dir):
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec_env == "batched":
        from segway_gym.envs.registration import ENV_IDS

        if env_id not in ENV_IDS:
            raise ConfigError(f"--vec-env batched serves {', '.join(ENV_IDS)}; use dummy or subproc for other envs")
        from segway_gym.rl.sb3 import SegwaySB3VecEnv

        venv = SegwaySB3VecEnv(num_envs=n_envs, seed=seed, **env_kwargs)
        return VecMonitor(venv, filename=str(monitor_dir / "monitor.csv"))
    cls = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}[vec_env]
    return sb3_make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                            monitor_dir=str(monitor_dir), vec_env_cls=cls)


def atomic_save(model, vecnormalize, path: Path, stats_path: Path | None = None) -> None:
    """Write ``path`` (a .zip) and its VecNormalize statistics so that a reader never sees half a file.

    The statistics go to ``stats_path``, by default ``<stem>_vecnormalize.pkl`` beside the model.
    """
    import pickle

    path = Path(path)
    buffer = io.BytesIO()
    model.save(buffer)
    _atomic_write(path, buffer.getvalue())
    if vecnormalize is not None:
        # VecNormalize.save pickles itself without its venv; do the same into memory.
        stats_path = stats_path or path.with_name(f"{path.stem}_{runs.VECNORMALIZE}")
        _atomic_write(stats_path, pickle.dumps(vecnormalize))


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def newest_checkpoint(run_dir: Path) -> tuple[Path, int] | None:
    found = []
    for path in (Path(run_dir) / runs.CHECKPOINTS).glob("checkpoint_*_steps.zip"):
        match = re.fullmatch(r"checkpoint_(\d+)_steps", path.stem)
        if match:
            found.append((int(match.group(1)), path))
    if not found:
        return None
    steps, path = max(found)
    return path, steps


class StopOnSignal:
    """Turns SIGINT/SIGTERM into a flag that the training callback checks at the next step."""

    def __init__(self):
        self.received: int | None = None
        self._previous = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.received = signum

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def make_callback(run_dir: Path, env_kwargs: dict, eval_freq: int, eval_episodes: int, eval_seed: int,
                  checkpoint_freq: int, stopper: StopOnSignal):
    """One SB3 callback: periodic evaluation against LQR (keeping the best model), checkpoints, signals."""
    from stable_baselines3.common.callbacks import BaseCallback

    class SegwayCallback(BaseCallback):
        def __init__(self):
            super().__init__()
            self.starts = evaluation.start_states(env_kwargs, eval_episodes, eval_seed)
            lqr_policy = baseline("lqr", env_kwargs)
            self.lqr = evaluation.summarize(evaluation.rollout(lqr_policy, env_kwargs, self.starts))
            self.best: tuple | None = None
            self.last_eval = self.last_checkpoint = 0
            self.history: list[dict] = []
            self.started = time.time()
            self.log_path = run_dir / runs.EVALUATIONS
            self.stopped_by_signal = False

        def vecnormalize(self):
            """The model's VecNormalize wrapper, or None where the run does not normalise."""
            from stable_baselines3.common.vec_env import VecNormalize

            env = self.model.get_env()
            return env if isinstance(env, VecNormalize) else None

        def _on_training_start(self) -> None:
            self.last_eval = self.last_checkpoint = self.num_timesteps

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last_eval >= eval_freq:
                self.last_eval = self.num_timesteps
                self.evaluate()
            if self.num_timesteps - self.last_checkpoint >= checkpoint_freq:
                self.last_checkpoint = self.num_timesteps
                self.checkpoint()
            if stopper.received is not None:
                self.stopped_by_signal = True
                return False
            return True

        def evaluate(self) -> dict:
            normalizer = self.vecnormalize()
            policy = SB3Policy(self.model, normalizer)
            metrics = evaluation.add_lqr_ratios(
                evaluation.summarize(evaluation.rollout(policy, env_kwargs, self.starts)), self.lqr)
            row = {"timesteps": self.num_timesteps, "wall_time_s": round(time.time() - self.started, 2), **metrics}
            self.history.append(row)
            new_file = not self.log_path.exists()
            with open(self.log_path, "a", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=list(row))
                if new_file:
                    writer.writeheader()
                writer.writerow(row)
            for key in ("success_rate", "mean_return", "mean_cost", "return_ratio_to_lqr", "cost_ratio_to_lqr"):
                self.logger.record(f"eval/{key}", metrics[key])
            score = (metrics["success_rate"], metrics["mean_return"])
            if self.best is None or score > self.best:
                self.best = score
                atomic_save(self.model, normalizer, run_dir / runs.BEST_MODEL)
            return row

        def checkpoint(self) -> Path:
            directory = run_dir / runs.CHECKPOINTS
            directory.mkdir(exist_ok=True)
            path = directory / f"checkpoint_{self.num_timesteps}_steps.zip"
            atomic_save(self.model, self.vecnormalize(), path)
            return path

    return SegwayCallback()
