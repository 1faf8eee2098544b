"""The layout of a training run folder, shared by train.py (which writes it) and evaluate.py (which reads it).

    RUN/config.yml                   the resolved config: enough to replay the run
    RUN/run.lock                     held (flock) while a train.py works in the folder
    RUN/model.zip, vecnormalize.pkl  the final model and its VecNormalize statistics
    RUN/best_model.zip (+ _vecnormalize.pkl), best.yml   the best evaluated model and its record
    RUN/evaluations.csv              every evaluation, in step order
    RUN/evaluations_abandoned.csv    evaluations of stretches a resume went back past
    RUN/checkpoints/                 rolling_<steps>_steps.zip (each evaluation), checkpoint_<steps>_steps.zip
                                     (every checkpoint_freq), each with _vecnormalize.pkl, _replay_buffer.pkl
    RUN/monitor/                     SB3 monitor CSVs: monitor.csv, then one more per resumed segment
    RUN/tensorboard/
"""

from __future__ import annotations

import re
from pathlib import Path

CONFIG = "config.yml"
LOCK = "run.lock"
MODEL = "model.zip"
BEST_MODEL = "best_model.zip"
BEST_RECORD = "best.yml"
VECNORMALIZE = "vecnormalize.pkl"
REPLAY_BUFFER = "replay_buffer.pkl"
CHECKPOINTS = "checkpoints"
EVALUATIONS = "evaluations.csv"
ABANDONED = "evaluations_abandoned.csv"
MONITOR = "monitor"
TENSORBOARD = "tensorboard"
ROLLING, PERIODIC = "rolling", "checkpoint"
CHECKPOINT_NAME = re.compile(r"(rolling|checkpoint)_(\d+)_steps")
RUN_FILES = (CONFIG, MODEL, BEST_MODEL, EVALUATIONS, BEST_RECORD)
"""Files whose presence means a folder holds (part of) a run."""


def vecnormalize_path(model_path: Path) -> Path:
    """Where a model's VecNormalize statistics live: the run's ``vecnormalize.pkl`` for ``model.zip``
    (RL Zoo's name), ``<stem>_vecnormalize.pkl`` beside any other model."""
    model_path = Path(model_path)
    if model_path.name == MODEL:
        return model_path.with_name(VECNORMALIZE)
    return model_path.with_name(f"{model_path.stem}_{VECNORMALIZE}")


def replay_buffer_path(model_path: Path) -> Path:
    """Where a checkpoint's replay buffer lives: ``<stem>_replay_buffer.pkl`` beside it."""
    model_path = Path(model_path)
    return model_path.with_name(f"{model_path.stem}_{REPLAY_BUFFER}")


def checkpoint_path(run_dir: Path, kind: str, steps: int) -> Path:
    return Path(run_dir) / CHECKPOINTS / f"{kind}_{steps}_steps.zip"


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """The run's checkpoints, newest first (the rolling one before the periodic one at equal steps)."""
    found = []
    for path in (Path(run_dir) / CHECKPOINTS).glob("*_steps.zip"):
        match = CHECKPOINT_NAME.fullmatch(path.stem)
        if match:
            found.append((int(match.group(2)), match.group(1) == ROLLING, path))
    return [(steps, path) for steps, _, path in sorted(found, reverse=True)]


def find_run_dir(model_path: Path) -> Path | None:
    """The run folder a model belongs to: its own folder, or the one above for a checkpoint."""
    model_path = Path(model_path)
    for folder in (model_path.parent, model_path.parent.parent):
        if (folder / CONFIG).is_file():
            return folder
    return None


def load_config(run_dir: Path) -> dict | None:
    """The run's saved config, or None where the folder has none (see experiment.read_config for checks)."""
    import yaml

    path = Path(run_dir) / CONFIG
    if not path.is_file():
        return None
    try:
        with open(path) as handle:
            config = yaml.safe_load(handle)
    except (OSError, yaml.YAMLError):
        return None
    return config if isinstance(config, dict) else None
