"""Loading SB3 models written by train.py as batch policies, with their VecNormalize statistics.

A model's algorithm comes from its run folder's ``config.yml`` (or ``algo=``),
its VecNormalize statistics from the same folder when there are any.

SB3 ``.zip`` files hold pickled Python objects: loading an untrusted one can run
arbitrary code. Load only models you trust.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from segway_gym.control.baselines import PolicyError
from segway_gym.rl import runs

ALGORITHMS = ("ppo", "sac", "td3", "a2c")


def algorithm_class(algo: str):
    import stable_baselines3

    if algo.lower() not in ALGORITHMS:
        raise PolicyError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGORITHMS)}")
    return getattr(stable_baselines3, algo.upper())


class SB3Policy:
    """A loaded SB3 model as a batch policy: VecNormalize'd observations, deterministic actions."""

    def __init__(self, model, obs_normalizer=None):
        self.model = model
        self.obs_normalizer = obs_normalizer
        self.observation_size = int(model.observation_space.shape[0])  # the leading columns it was trained on

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)
        action, _ = self.model.predict(obs, deterministic=True)
        return np.clip(action, -1.0, 1.0)


def model_settings(path: Path, algo: str | None) -> tuple[str, str | None, dict]:
    """The algorithm, env id and saved env kwargs of a model in a run folder (env id None if unknown)."""
    config = runs.load_config(path.parent) or {}
    algo = algo or config.get("algo")
    if not algo:
        raise PolicyError(f"{path}: no {runs.CONFIG} beside it names the algorithm; pass --algo")
    return str(algo), config.get("env_id"), dict(config.get("env_kwargs") or {})


def check_model_file(path: str | Path) -> Path:
    """``path`` if it is a readable SB3 zip, else PolicyError (nothing is unpickled here)."""
    path = Path(path)
    if not path.is_file():
        raise PolicyError(f"{path}: no such model file")
    if not zipfile.is_zipfile(path):
        raise PolicyError(f"{path}: not an SB3 model (not a zip file)")
    with zipfile.ZipFile(path) as archive:
        if "data" not in archive.namelist():
            raise PolicyError(f"{path}: not an SB3 model (no 'data' entry in the zip)")
    return path


def load_model(path: str | Path, env_kwargs: dict, algo: str | None = None) -> SB3Policy:
    """Load an SB3 model (and its VecNormalize statistics) and check its spaces against the env."""
    path = check_model_file(path)
    algo, _, _ = model_settings(path, algo)
    cls = algorithm_class(algo)
    try:
        model = cls.load(path, device="cpu")
    except Exception as error:  # SB3 raises many kinds for a damaged or foreign file
        raise PolicyError(
            f"{path}: cannot be loaded as a {algo.upper()} model ({type(error).__name__}: {error})") from None

    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    probe = SegwaySB3VecEnv(num_envs=1, **env_kwargs)
    size, env_size = model.observation_space.shape, probe.observation_space.shape
    if len(size) != 1 or not 4 <= size[0] <= env_size[0]:
        raise PolicyError(f"{path}: the model observes shape {size}, the env gives {env_size} "
                          f"(a model may read the first columns of a longer observation, not more)")
    if model.action_space.shape != probe.action_space.shape:
        raise PolicyError(f"{path}: the model acts with shape {model.action_space.shape}, "
                          f"the env takes {probe.action_space.shape}")
    normalizer = None
    stats = runs.vecnormalize_for(path)
    if stats is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        try:
            normalizer = VecNormalize.load(str(stats), probe)
        except Exception as error:
            raise PolicyError(f"{stats}: cannot be loaded as VecNormalize statistics ({error})") from None
        normalizer.training = False
        normalizer.norm_reward = False
    return SB3Policy(model, normalizer)
