"""SB3 models written as pickle-free policies (.npz, .onnx, .c): ``export.py MODEL --out FILE`` runs
:func:`export_model`, which reads the model's actor with :func:`segway_gym.rl.actor.from_sb3`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from segway_gym.export import ExportedPolicy, write
from segway_gym.rl.actor import from_sb3


def export_model(model_path: str | Path, out: str | Path, algo: str | None = None,
                 trust_pickle: bool = False, c_name: str | None = None) -> tuple[ExportedPolicy, list[Path]]:
    """Export a train.py or RL Zoo model (with the statistics and task of its run) to ``out``; the model is read
    without unpickling unless ``trust_pickle`` (:func:`segway_gym.rl.models.load_model`); ``c_name`` names the
    function of a ``.c`` export."""
    import stable_baselines3

    from segway_gym.control.planar.estimation import FilteredPolicy
    from segway_gym.envs import registration
    from segway_gym.rl import models
    from segway_gym.version import __version__

    model_path = Path(model_path)
    algo, env_id, env_kwargs = models.model_settings(model_path, algo)
    env_id = env_id or registration.DEFAULT_ENV_ID
    known = env_id in registration.ALL_ENV_IDS
    task = registration.env_kwargs(env_id, env_kwargs) if known else env_kwargs
    loaded = models.load_model(model_path, task, algo, trust_pickle, env_id=env_id)
    extra = {}
    if isinstance(loaded, FilteredPolicy):  # the filter goes with it, designed for the task it is exported for
        extra["observation_filter"] = loaded.exported_filter()
        loaded = loaded.policy
    digest = hashlib.sha256(model_path.read_bytes()).hexdigest()
    policy = from_sb3(loaded.policy, loaded.obs_normalizer, loaded.frame_stack, algo=algo, env_id=env_id,
                      env_kwargs=env_kwargs, **extra,
                      source={"model": model_path.name, "sha256": digest},
                      versions={"segway_gym": __version__,
                                "stable_baselines3": stable_baselines3.__version__})
    return policy, write(policy, out, c_name)
