"""A run folder's files, written whole and read back as :mod:`segway_gym.rl.runs` lays them out.

* **Every file is written whole** (to a temporary file, then renamed): a reader,
  or a run killed mid-write, never sees half a model.
* **One run per folder.** A train.py holds ``run.lock`` (an ``flock``, released
  even by kill -9) while it works; a second one is refused. A new run refuses a
  folder that holds another run's files.
* **Nothing logged is lost or overwritten by a worse thing**: ``best_model.zip``
  is replaced only by a better one than ``best.yml`` records, and the
  evaluations a resume goes back past move to ``evaluations_abandoned.csv``.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import os
import pickle
from datetime import datetime
from pathlib import Path

import yaml

from segway_gym.errors import ConfigError
from segway_gym.rl import normalization, runs
from segway_gym.rl.config import check_config
from segway_gym.rl.hyperparams import read_yaml
from segway_gym.rl.scoring import score
from segway_gym.sim.validation import writable_folder

ROLLING_KEPT = 2
"""Rolling checkpoints kept: the newest, and one more in case the newest is damaged."""


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that no reader (and no killed run) ever sees half of it; a write that fails
    (a full disk) leaves the old file as it was and no temporary file behind."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


def save_model(model, vecnormalize, path: Path, replay_buffer: bool = False) -> None:
    """A model, its VecNormalize statistics and (optionally) its replay buffer, each written whole.

    The statistics and the buffer go first, so that a model file never lacks them.
    """
    path = Path(path)
    if vecnormalize is not None:
        # The arrays are what evaluation and export read without unpickling; the pickle is SB3's own format,
        # which a resume loads. VecNormalize.save pickles itself without its venv; the same into memory.
        atomic_write(runs.vecnormalize_arrays_path(path), normalization.arrays(vecnormalize))
        atomic_write(runs.vecnormalize_path(path), pickle.dumps(vecnormalize))
    if replay_buffer:
        buffer = io.BytesIO()
        model.save_replay_buffer(buffer)
        atomic_write(runs.replay_buffer_path(path), buffer.getvalue())
    buffer = io.BytesIO()
    model.save(buffer)
    atomic_write(path, buffer.getvalue())


def write_yaml(path: Path, data: dict) -> None:
    atomic_write(path, yaml.safe_dump(data, sort_keys=False).encode())


class RunLock:
    """``flock`` on the folder's run.lock while a train.py works there; the kernel drops it when the process
    ends, however it ends."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / runs.LOCK
        self._handle = None

    def __enter__(self) -> RunLock:
        try:
            handle = open(self.path, "a+")
        except OSError as error:
            raise ConfigError(f"{self.path.parent}: cannot write there ({error.strerror or error}); a run needs its "
                              f"folder writable") from None
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            handle.close()
            raise ConfigError(f"{self.path.parent}: another train.py is working in this folder ({holder}); "
                              f"wait for it or choose another folder") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} since {datetime.now():%Y-%m-%d %H:%M:%S}")
        handle.flush()
        self._handle = handle
        return self

    def __exit__(self, *exc) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None


class RunFolder:
    """A run folder's files, read and written as :mod:`segway_gym.rl.runs` lays them out."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def prepare_new(self) -> None:
        """Make the folder for a new run, or refuse: it holds a run, another run's files, or cannot be written."""
        if (self.path / runs.CONFIG).exists():  # never mix two runs' logs and models in one folder
            raise ConfigError(f"--out {self.path}: already holds a run ({runs.CONFIG}); continue it with "
                              f"--resume {self.path} or choose another folder")
        foreign = [name for name in runs.RUN_FILES if (self.path / name).exists()] + \
            [f"{runs.CHECKPOINTS}/{p.name}" for p in (self.path / runs.CHECKPOINTS).glob("*.zip")]
        if foreign:
            raise ConfigError(f"--out {self.path}: holds another run's files ({', '.join(foreign[:3])}) but no "
                              f"{runs.CONFIG}; choose an empty folder")
        try:
            writable_folder(self.path, "--out")
        except ValueError as error:
            raise ConfigError(str(error)) from None

    def read_config(self) -> dict:
        path = self.path / runs.CONFIG
        if not path.is_file():
            raise ConfigError(f"--resume {self.path}: no {runs.CONFIG} there")
        return check_config(read_yaml(path, "run config"), path)

    def write_config(self, config: dict) -> None:
        write_yaml(self.path / runs.CONFIG, config)

    # Segments: the stretches a run was trained in, one per start or resume.
    def next_segment(self) -> int:
        monitor = self.path / runs.MONITOR
        return sum(1 for _ in monitor.glob("*monitor.csv")) + sum(1 for p in monitor.glob("segment*") if p.is_dir())

    def monitor_target(self, segment: int, batched: bool) -> Path:
        """Where this segment's monitor writes: a file for the batched VecMonitor, a folder for SB3's Monitors."""
        monitor = self.path / runs.MONITOR
        monitor.mkdir(parents=True, exist_ok=True)
        if batched:
            return monitor / ("monitor.csv" if segment == 0 else f"segment{segment}.monitor.csv")
        return monitor if segment == 0 else monitor / f"segment{segment}"

    # Evaluations.
    def append_evaluation(self, row: dict) -> None:
        """Add a row to ``evaluations.csv``, the file written whole as every file of the run is."""
        write_log(self.path / runs.EVALUATIONS, [*self.evaluations(), row])

    def evaluations(self, name: str = runs.EVALUATIONS) -> list[dict]:
        """The rows of an evaluation log, checked (:func:`read_log`); [] where there is none."""
        return read_log(self.path / name)

    def abandon_after(self, steps: int) -> int:
        """Move the evaluations after ``steps`` (a stretch a resume goes back past) to the abandoned log."""
        rows = self.evaluations()
        kept = [r for r in rows if step_of(r) <= steps]
        gone = rows[len(kept):]
        if gone:
            stamp = datetime.now().isoformat()
            abandoned = self.evaluations(runs.ABANDONED)
            write_log(self.path / runs.ABANDONED, [*abandoned, *({"abandoned_at": stamp, **row} for row in gone)])
            write_log(self.path / runs.EVALUATIONS, kept)
        return len(gone)

    def wall_time(self) -> float:
        """Seconds the run has trained so far, as its last kept evaluation says (0 before the first): where a
        resumed segment's ``wall_time_s`` goes on from."""
        rows = self.evaluations()
        try:
            return float(rows[-1]["wall_time_s"]) if rows else 0.0
        except (KeyError, ValueError):
            return 0.0

    # The best model's record.
    def best_record(self) -> dict | None:
        path = self.path / runs.BEST_RECORD
        if not path.is_file():
            return None
        record = read_yaml(path, "best-model record")
        return record if isinstance(record, dict) and "score" in record else None

    def save_best(self, model, vecnormalize, row: dict) -> None:
        save_model(model, vecnormalize, self.path / runs.BEST_MODEL)
        write_yaml(self.path / runs.BEST_RECORD, {"timesteps": int(row["timesteps"]),
                                                  "score": [float(v) for v in score(row)],
                                                  "success_rate": float(row["success_rate"]),
                                                  "mean_return": float(row["mean_return"]),
                                                  "cost_ratio_to_lqr": float(row["cost_ratio_to_lqr"]),
                                                  **({"roa_fraction": float(row["roa_fraction"])}
                                                     if "roa_fraction" in row else {})})

    # Checkpoints.
    def save_checkpoint(self, model, vecnormalize, kind: str, keep_buffer: bool) -> Path:
        path = runs.checkpoint_path(self.path, kind, model.num_timesteps)
        path.parent.mkdir(exist_ok=True)
        save_model(model, vecnormalize, path, replay_buffer=keep_buffer)
        if kind == runs.ROLLING:
            rolling = [p for _, p in runs.checkpoints(self.path) if p.name.startswith(runs.ROLLING)]
            for old in rolling[ROLLING_KEPT:]:
                for file in (old, runs.vecnormalize_path(old), runs.vecnormalize_arrays_path(old),
                             runs.replay_buffer_path(old)):
                    file.unlink(missing_ok=True)
        return path


def step_of(row: dict) -> int:
    return int(float(row["timesteps"]))


def read_log(path: Path) -> list[dict]:
    """The rows of a CSV log of the run (``evaluations.csv`` and its abandoned twin), each with a number of
    steps: a one-line ConfigError naming the file and the row for anything else (not text, no ``timesteps``
    column, a row cut short or too long, a step that is not a number); [] where the file is missing."""
    path = Path(path)
    if not path.is_file():
        return []
    try:
        with open(path, newline="") as handle:
            table = list(csv.reader(handle))
    except (UnicodeDecodeError, csv.Error) as error:
        raise ConfigError(f"{path}: not a CSV log of evaluations ({error})") from None
    if not table:
        return []
    header, rows = table[0], table[1:]
    if "timesteps" not in header:
        raise ConfigError(f"{path}: not a log of evaluations (its header has no 'timesteps' column)")
    checked = []
    for number, cells in enumerate(rows, start=2):
        if len(cells) != len(header):
            raise ConfigError(f"{path}: line {number} has {len(cells)} of the {len(header)} columns (cut short or "
                              f"joined); repair or remove that line, then resume")
        row = dict(zip(header, cells, strict=True))
        try:
            step = float(row["timesteps"])
        except ValueError:
            step = float("nan")
        if not (step >= 0 and step == int(step)):
            raise ConfigError(f"{path}: line {number}: timesteps {row['timesteps']!r} is not a number of steps")
        checked.append(row)
    return checked


def write_log(path: Path, rows: list[dict]) -> None:
    """A CSV log, written whole (:func:`atomic_write`); the columns are every row's, in the order they come. A log
    of no rows (a resume that went back past every evaluation) is an empty file, which reads as no rows."""
    if not rows:
        atomic_write(Path(path), b"")
        return
    columns = list(dict.fromkeys(key for row in rows for key in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, restval="")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(Path(path), buffer.getvalue().encode())

