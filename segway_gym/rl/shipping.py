"""Shipping a trained agent with the package: export it to ``segway_gym/pretrained/``, measure it, record it.

``python bench/ship_pretrained.py RUN/best_model.zip`` runs :func:`ship`: the
model becomes ``pretrained/<env_id>/<name>.npz`` (the name is the algorithm's, or a
variant's such as ``ppo-roa`` for an agent trained with another packaged
hyperparameter file) and its manifest entry records
how it was trained (the run's config, seed and steps, the commit, the file) and two
evaluations against LQR on the task it was trained on: the reported figures
(``episodes`` starts from evaluate.py's ``seed``) and a short check that the
tests repeat, so that a change to the env that breaks a shipped agent fails CI.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from segway_gym import pretrained
from segway_gym.control.families import control_of
from segway_gym.export import with_memory
from segway_gym.rl import models, runs
from segway_gym.rl.config import source_commit

CHECK_MARGIN = 0.05
"""How much dearer than when it shipped (relative cost to LQR) the check lets an agent become."""


def zip_timesteps(path: Path) -> int | None:
    """The steps a saved SB3 model had trained for, from the JSON ``data`` entry of its zip (no unpickling)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            return int(json.loads(archive.read("data"))["num_timesteps"])
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile):
        return None


def hyperparams_file(config: dict) -> str | None:
    """The packaged hyperparameter file a run was trained with, relative to segway_gym/hyperparams/ (None: the
    algorithm's own), read from the train.py command its config records; ValueError for a file from elsewhere."""
    import shlex

    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR

    words = shlex.split(config.get("command") or "")
    if "--hyperparams" not in words:
        return None
    given = Path(words[words.index("--hyperparams") + 1])
    for base in (Path.cwd(), HYPERPARAMS_DIR.parent.parent):
        path = (base / given).resolve()
        if path.is_file() and path.is_relative_to(HYPERPARAMS_DIR):
            return path.relative_to(HYPERPARAMS_DIR).as_posix()
    raise ValueError(f"the run was trained with --hyperparams {given}, not a file of {HYPERPARAMS_DIR}: ship agents "
                     f"of packaged configurations only, so that the tests can check them against it")


def ship(model_path: str | Path, algo: str | None = None, episodes: int = 100, seed: int = 0,
         check_episodes: int = 20, check_seed: int = 1, name: str | None = None) -> dict:
    """Export ``model_path`` into the package as ``name`` (the algorithm's by default), measure it and write
    its manifest entry; returns the entry."""
    from segway_gym.envs import registration
    from segway_gym.rl.export import export_model

    model_path = Path(model_path)
    algo, env_id, _ = models.model_settings(model_path, algo)
    # Everything that can refuse the agent comes before anything is written into the package.
    name = name or algo
    if not name.replace("-", "").replace("_", "").isalnum():
        raise ValueError(f"name must be letters, digits, - and _ (it becomes a file name), got {name!r}")
    run_dir = runs.find_run_dir(model_path)
    config = (runs.load_config(run_dir) if run_dir is not None else None) or {}
    hyperparams = hyperparams_file(config)
    with tempfile.TemporaryDirectory() as folder:
        policy, _ = export_model(model_path, Path(folder) / "policy.npz", algo)
    env_id = policy.metadata["env_id"]
    task = registration.env_kwargs(env_id, policy.metadata["env_kwargs"])
    family = control_of(env_id)
    score_against_lqr, reported = family.score_against_lqr, family.reported
    acting = with_memory(policy)  # as pretrained.load gives it: a filter or an LSTM keeps its state per episode
    figures = score_against_lqr(acting, task, episodes, seed)
    check = score_against_lqr(acting, task, check_episodes, check_seed)
    relative = Path(env_id) / f"{name}.npz"
    (pretrained.HERE / relative).parent.mkdir(parents=True, exist_ok=True)
    policy.save(pretrained.HERE / relative)
    entry = {
        "file": relative.as_posix(),
        "training": {"algo": algo, "env_id": env_id, "seed": config.get("seed"), "steps": zip_timesteps(model_path),
                     "model": model_path.name, "command": config.get("command"),
                     "hyperparams": hyperparams,
                     "commit": config.get("commit") or source_commit(),
                     "config": config.get("hyperparams"), "env_kwargs": config.get("env_kwargs") or {}},
        # Only the figures the task has (a two-wheeled task's metrics of the other task are NaN): plain JSON.
        "figures": {"episodes": episodes, "seed": seed,
                    **{key: figures[key] for key in reported if figures[key] == figures[key]}},
        "check": {"episodes": check_episodes, "seed": check_seed, "success_rate": check["success_rate"],
                  "cost_ratio_to_lqr": check["cost_ratio_to_lqr"],
                  "max_cost_ratio_to_lqr": check["cost_ratio_to_lqr"] * (1 + CHECK_MARGIN)},
    }
    manifest = pretrained.manifest() if pretrained.MANIFEST.is_file() else {}
    manifest.setdefault(env_id, {})[name] = entry
    pretrained.MANIFEST.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return entry
