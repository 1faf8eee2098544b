"""The layout of a training run folder, shared by train.py (which writes it) and evaluate.py (which reads it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

CONFIG = "config.yml"
MODEL = "model.zip"
BEST_MODEL = "best_model.zip"
VECNORMALIZE = "vecnormalize.pkl"
CHECKPOINTS = "checkpoints"
EVALUATIONS = "evaluations.csv"
MONITOR = "monitor"
TENSORBOARD = "tensorboard"


def vecnormalize_for(model_path: Path) -> Path | None:
    """The VecNormalize statistics that belong to a model: ``<stem>_vecnormalize.pkl``, else the run's."""
    model_path = Path(model_path)
    for candidate in (model_path.with_name(f"{model_path.stem}_{VECNORMALIZE}"), model_path.parent / VECNORMALIZE):
        if candidate.is_file():
            return candidate
    return None


def load_config(run_dir: Path) -> dict[str, Any] | None:
    """The run's saved config, or None where the folder has none."""
    import yaml

    path = Path(run_dir) / CONFIG
    if not path.is_file():
        return None
    with open(path) as handle:
        config = yaml.safe_load(handle)
    return config if isinstance(config, dict) else None
