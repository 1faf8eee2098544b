"""Hyperparameter search and seed sweeps on Optuna: every trial is a train.py run, any number of workers.

A study lives in an Optuna storage: by default a journal file, ``DIR/study.log``
(safe for several worker processes on one machine, with no server; Optuna advises
against SQLite for parallel workers), or any RDB URL Optuna takes, such as
``postgresql+psycopg://user@host/db``, which workers on many machines share.

Each trial trains with train.py's own code into ``DIR/trials/trial_NNNN/`` (a
normal run folder), reports each periodic evaluation to Optuna for pruning, and
is worth :func:`trial_value` of the model it kept (its ``best.yml``): the cost per
step relative to LQR, plus :data:`FAILURE_PENALTY` per unit of missing success
rate, minimised. A trial stopped by a signal or killed (SIGKILL) is marked failed
and queued again; the retry continues the same run folder from its newest
checkpoint. The study's budget counts finished, pruned, running and queued trials,
not failed ones.

The search space is data: the ``search:`` section of the hyperparameter files
(:mod:`segway_gym.rl.search_space`). A seed sweep is the same engine over a grid
of seeds, with the configuration fixed. What a study leaves at the end (its
``best.yml``, summary and plots) is :mod:`segway_gym.rl.study_report`'s.
"""

from __future__ import annotations

import math
import os
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from segway_gym.errors import ConfigError, RunError
from segway_gym.rl import runs
from segway_gym.rl.config import check_seed
from segway_gym.rl.search_space import Dimension, centre, load_space, set_path
from segway_gym.rl.signals import StopOnSignal

FAILURES_IN_A_ROW = 3
"""A worker stops after this many trials in a row fail (a failure that always happens would otherwise start
trial after trial without end)."""
MAX_NAME = 200
"""The longest study name: it names the study in its storage and heads best.yml and summary.md."""
FAILURE_PENALTY = 100.0
"""What a trial's value adds per unit of success rate its best model lacks (so 0.9 success adds 10)."""
JOURNAL = "study.log"
TRIALS = "trials"


def trial_value(row: dict) -> float:
    """What a trial minimises, from an evaluation row (train.py's best.yml or evaluations.csv)."""
    return float(row["cost_ratio_to_lqr"]) + FAILURE_PENALTY * (1.0 - float(row["success_rate"]))


@dataclass
class Study:
    """What a tune.py command names: the study, where it lives, and how its trials train."""

    algo: str
    env_id: str
    name: str
    out: Path
    trials: int
    storage: str | None = None
    hyperparams_path: Path | None = None
    overrides: list[str] = field(default_factory=list)
    env_kwargs: list[str] = field(default_factory=list)
    timesteps: int | None = None
    seed: int = 0
    seeds: list[int] | None = None  # a seed sweep: the configuration fixed, one trial per seed
    threads: int = 1
    pruner: Any = "median"  # "median", "none", or an Optuna pruner
    warmup: float = 0.25
    sampler_seed: int | None = None

    def __post_init__(self) -> None:
        """What can be checked before any trial: the study's name and the seeds (ConfigError, one line)."""
        if not isinstance(self.name, str) or not self.name.strip() or not self.name.isprintable() \
                or len(self.name) > MAX_NAME:
            raise ConfigError(f"--study must be a name of printable characters on one line (at most {MAX_NAME}), "
                              f"got {self.name!r}")
        check_seed(self.seed, "--seed")
        for seed in self.seeds or []:
            check_seed(seed, "--seeds")

    def storage_object(self):
        import optuna

        if self.storage:
            return rdb_storage(self.storage)
        from optuna.storages.journal import JournalFileBackend

        self.out.mkdir(parents=True, exist_ok=True)
        return optuna.storages.JournalStorage(JournalFileBackend(str(self.out / JOURNAL)))

    def open(self, worker: int = 0):
        """The Optuna study (created on first use), with this worker's sampler and the pruner."""
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        seed = None if self.sampler_seed is None else self.sampler_seed + worker
        if self.seeds is not None:  # the seeds are queued as trials (prepare); Optuna's GridSampler would stop
            sampler = optuna.samplers.RandomSampler(seed=seed)  # the study itself, which ask-and-tell cannot
            pruner = optuna.pruners.NopPruner()
        else:
            sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(10, max(2, self.trials // 3)))
            if not isinstance(self.pruner, str):
                pruner = self.pruner
            elif self.pruner == "median":  # after 5 trials and the warm-up, stop a trial below the median
                pruner = optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=self.warmup_steps())
            else:
                pruner = optuna.pruners.NopPruner()
        study = optuna.create_study(study_name=self.name, storage=self.storage_object(), direction="minimize",
                                    sampler=sampler, pruner=pruner, load_if_exists=True)
        recorded = study.user_attrs.get("command")
        mine = {"algo": self.algo, "env_id": self.env_id, "seeds": self.seeds}
        if recorded is None:
            study.set_user_attr("command", mine)
        elif recorded != mine:
            raise ConfigError(f"study {self.name!r} was made for {recorded}, not {mine}: choose another --study")
        return study

    def base_config(self, edit=None, seed: int | None = None) -> dict:
        from segway_gym.rl.config import new_config

        return new_config(self.algo, self.env_id, self.env_kwargs, self.seed if seed is None else seed, "batched",
                          "cpu", self.threads, self.hyperparams_path, self.overrides, timesteps=self.timesteps,
                          command="tune.py", edit=edit)

    def warmup_steps(self) -> int:
        return int(self.warmup * self.base_config()["hyperparams"]["n_timesteps"])

    def space(self) -> list[Dimension]:
        return [] if self.seeds is not None else load_space(self.algo, self.env_id, self.hyperparams_path)


def in_memory(url: str) -> bool:
    """Whether an RDB URL names an in-memory SQLite database (``sqlite://``, ``sqlite:///:memory:``,
    ``mode=memory``).

    >>> in_memory("sqlite:///:memory:"), in_memory("sqlite://"), in_memory("sqlite:///study.db")
    (True, True, False)
    """
    try:
        from sqlalchemy.engine import make_url

        parsed = make_url(url)
    except Exception:  # a malformed URL: RDBStorage says why
        return False
    if parsed.get_backend_name() != "sqlite":
        return False
    database = (parsed.database or "").strip()
    return database in ("", ":memory:") or parsed.query.get("mode") == "memory" or "mode=memory" in database


def rdb_storage(url: str):
    """Optuna's storage of an RDB URL, connected; a one-line ConfigError (the password hidden) where the URL is
    malformed, names a database or driver that is not installed, or the server cannot be reached."""
    import optuna

    if in_memory(url):
        raise ConfigError(f"--storage {url}: an in-memory SQLite database lives and dies with one process, so each "
                          f"worker would search a study of its own and nothing would be kept; give a file "
                          f"(sqlite:///study.db), or leave --storage out for the journal file")
    try:
        return optuna.storages.RDBStorage(url)
    except Exception as error:  # SQLAlchemy raises many kinds, with long messages: the first line says it
        try:
            from sqlalchemy.engine import make_url

            shown = make_url(url).render_as_string(hide_password=True)
        except Exception:
            shown = url.split("@")[-1] if "@" in url else url
        reason = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise ConfigError(f"--storage {shown}: {type(error).__name__}: {reason}") from None


class Interrupted(Exception):
    """A signal stopped the trial's run; it is queued again, to continue from its checkpoint."""


def objective(study_spec: Study, space: list[Dimension], trial, say) -> float:
    """Train one trial (or continue a retried one) and return :func:`trial_value` of the model it kept."""
    import optuna

    from segway_gym.rl import experiment
    from segway_gym.rl.folder import RunFolder, step_of

    resume = trial.user_attrs.get("resume_from")
    seed = trial.suggest_categorical("seed", list(study_spec.seeds)) if study_spec.seeds is not None else None
    sampled = {dim.path: dim.suggest(trial) for dim in space}

    def edit(hyperparams):
        for dim in space:
            set_path(hyperparams, dim.path, dim.value(sampled[dim.path]))

    best = math.inf

    def on_evaluation(row) -> bool:
        nonlocal best
        best = min(best, trial_value(row))
        trial.report(best, step_of(row))
        return not trial.should_prune()

    quiet = lambda message: None  # noqa: E731  (one line per trial is printed by the worker)
    if resume and runs.checkpoints(Path(resume)):
        folder = Path(resume)
        steps = runs.checkpoints(folder)[0][0]
        for row in RunFolder(folder).evaluations():  # what it reported before it stopped
            if step_of(row) <= steps:
                on_evaluation(row)
        config, path, callback = experiment.run(None, None, resume=folder, progress_bar=False, say=quiet,
                                                on_evaluation=on_evaluation)
    else:
        folder = study_spec.out / TRIALS / f"trial_{trial.number:04d}"
        config = study_spec.base_config(edit if space else None, seed)
        trial.set_user_attr("run_dir", str(folder))
        config, path, callback = experiment.run(config, folder, progress_bar=False, say=quiet,
                                                on_evaluation=on_evaluation)
    trial.set_user_attr("run_dir", str(path))
    # The storage holds what the summary needs, for trials whose run folder is on another machine.
    trial.set_user_attr("hyperparams", config["hyperparams"])
    if callback is None:
        raise Interrupted(str(path))
    record = RunFolder(path).best_record()
    if record is None:
        raise ConfigError(f"{path}: the run kept no best model")
    trial.set_user_attr("best", {key: record[key] for key in ("timesteps", "success_rate", "cost_ratio_to_lqr",
                                                              "mean_return") if key in record})
    if callback.stopped_early:
        raise optuna.TrialPruned()
    return trial_value(record)


HEARTBEAT_S = 30.0
"""How often a worker records that its trial is alive (the ``heartbeat`` user attribute, a Unix time)."""
GRACE_S = 150.0
"""A running trial whose heartbeat is older than this is taken for dead, whichever machine ran it."""


class Heartbeat:
    """A thread that stamps the running trial's ``heartbeat`` every :data:`HEARTBEAT_S` (Optuna's own heartbeat
    runs only inside ``study.optimize`` and only for RDB storages; this one serves both, with ask and tell)."""

    def __init__(self, trial):
        import threading

        self.trial, self.stop = trial, threading.Event()
        self.thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self):
        import time

        while not self.stop.wait(HEARTBEAT_S):
            try:
                self.trial.set_user_attr("heartbeat", time.time())
            except Exception:  # the trial ended meanwhile, or the storage is briefly unreachable
                pass

    def __enter__(self):
        import time

        self.trial.set_user_attr("heartbeat", time.time())
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()


def recover_stale(study) -> int:
    """Trials left running by a dead worker: marked failed and queued again (the retry continues their run
    folder). Dead means a process of this machine that is gone, or a heartbeat older than :data:`GRACE_S`.
    Returns how many."""
    import time

    import optuna

    host, count, now = socket.gethostname(), 0, time.time()
    for frozen in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        worker = frozen.user_attrs.get("worker") or {}
        if worker.get("host") == host:
            dead = not _alive(int(worker.get("pid", 0)))
        else:
            dead = now - float(frozen.user_attrs.get("heartbeat", now)) > GRACE_S
        if not dead:
            continue
        try:
            study.tell(frozen.number, state=optuna.trial.TrialState.FAIL)
        except (RuntimeError, ValueError):  # another worker told it first
            continue
        requeue(study, frozen)
        count += 1
    return count


def _alive(pid: int) -> bool:
    """Whether process ``pid`` of this machine runs (a zombie, killed but not yet reaped, does not)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return True


def requeue(study, frozen) -> None:
    """Queue a failed trial again with its parameters, to continue its run folder; the configuration the space is
    centred on stays marked as such (``baseline``)."""
    attrs = {"retry_of": frozen.number}
    if frozen.user_attrs.get("run_dir"):
        attrs["resume_from"] = frozen.user_attrs["run_dir"]
    if frozen.user_attrs.get("baseline"):
        attrs["baseline"] = True
    study.enqueue_trial(frozen.params, user_attrs=attrs, skip_if_exists=False)


def budget_left(study, total: int) -> bool:
    """Whether the study still wants a trial: fewer than ``total`` finished, pruned, running or queued."""
    import optuna

    states = optuna.trial.TrialState
    counted = study.get_trials(deepcopy=False, states=(states.COMPLETE, states.PRUNED, states.RUNNING,
                                                       states.WAITING))
    waiting = any(t.state == states.WAITING for t in counted)
    return waiting or len(counted) < total


OVER_BUDGET = "over_budget"
"""The user attribute of a trial that a worker asked for in the same moment as another took the study's last
place: it is told FAIL at once, never trained, and counts nowhere."""


def over_budget(study, number: int, total: int) -> bool:
    """Whether trial ``number``, just asked for, came after the study's ``total`` places were taken: two workers
    can both see one place left and both ask, and then the later of the two gives its place up. A trial from
    the queue (a requeued or enqueued configuration) is never given up: the queue counts in the budget."""
    import optuna

    states = optuna.trial.TrialState
    counted = study.get_trials(deepcopy=False, states=(states.COMPLETE, states.PRUNED, states.RUNNING,
                                                       states.WAITING))
    this = next((t for t in counted if t.number == number), None)
    if this is not None and "fixed_params" in this.system_attrs:
        return False
    return sum(t.number < number for t in counted) >= total


def prepare(study_spec: Study) -> None:
    """Open (or create) the study before any worker starts. A new search queues, as trial 0, the configuration
    its space is centred on, so that the study scores it beside what it finds; a new sweep queues its seeds."""
    study = study_spec.open()
    space = study_spec.space()
    if study.trials:
        return
    if study_spec.seeds is not None:
        for seed in study_spec.seeds:
            study.enqueue_trial({"seed": seed})
        return
    base = centre(space, study_spec.base_config()["hyperparams"])
    if base:
        study.enqueue_trial(base, user_attrs={"baseline": True})


def work(study_spec: Study, worker: int = 0, say=print) -> str:
    """One worker: trials until the budget is spent, a signal stops it, or :data:`FAILURES_IN_A_ROW` trials in a
    row fail. Returns why it stopped: ``done``, ``interrupted`` or ``failing``.

    A Ctrl-C or SIGTERM is a flag the worker checks between trials (a run inside a trial checks it at each step):
    one that arrives as a trial ends, after its run has stopped looking, still stops the worker there.
    """
    import optuna

    states = optuna.trial.TrialState
    study = study_spec.open(worker)
    space = study_spec.space()
    failures = []
    with StopOnSignal() as stop:
        while stop.received is None:
            recovered = recover_stale(study)
            if recovered:
                say(f"worker {worker}: {recovered} trial(s) left running by a dead worker are queued again")
            if not budget_left(study, study_spec.trials):
                return "done"
            trial = study.ask()
            if over_budget(study, trial.number, study_spec.trials):
                trial.set_user_attr(OVER_BUDGET, True)
                study.tell(trial, state=states.FAIL)
                return "done"
            trial.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
            try:
                with Heartbeat(trial):
                    value = objective(study_spec, space, trial, say)
            except optuna.TrialPruned:
                study.tell(trial, state=states.PRUNED)
                say(_line(study, study_spec.trials, trial.number, worker, "pruned"))
                failures = []
                continue
            except Interrupted:
                frozen = study.tell(trial, state=states.FAIL)
                requeue(study, frozen)
                say(f"worker {worker}: trial {trial.number} stopped by a signal; queued again (run the same "
                    f"command to resume)")
                return "interrupted"
            except (ConfigError, RunError, ValueError, TypeError) as error:  # RunError: a full disk (an OSError)
                trial.set_user_attr("error", str(error))
                study.tell(trial, state=states.FAIL)
                say(f"worker {worker}: trial {trial.number} failed: {error}")
                failures.append(str(error))
                if len(failures) >= FAILURES_IN_A_ROW:
                    say(f"worker {worker}: stopping: the last {len(failures)} trials failed in a row, the last "
                        f"with: {failures[-1]}; fix the configuration, then run the same command")
                    return "failing"
                continue
            failures = []
            study.tell(trial, value)
            say(_line(study, study_spec.trials, trial.number, worker, f"value {value:.4g}"))
    say(f"worker {worker}: stopped by signal {stop.received} between trials (run the same command to resume)")
    return "interrupted"


def _line(study, total: int, number: int, worker: int, outcome: str) -> str:
    import optuna

    states = optuna.trial.TrialState
    try:
        best = study.best_trial
        tail = f"best {best.value:.4g} (trial {best.number})"
    except ValueError:
        tail = "no finished trial yet"
    trials = study.get_trials(deepcopy=False)
    done = sum(t.state in (states.COMPLETE, states.PRUNED) for t in trials)
    failed = sum(t.state == states.FAIL and not t.user_attrs.get(OVER_BUDGET) for t in trials)  # queued again
    failed = f", {failed} failed" if failed else ""
    return f"trial {number} (worker {worker}): {outcome}; {done}/{total} done{failed}; {tail}"


def sweep_runs(study_spec: Study) -> dict[int, Path]:
    """A seed sweep's finished runs: each seed's run folder (the newest retry's, where one was retried)."""
    import optuna

    if study_spec.seeds is None:
        raise ValueError("sweep_runs: the study is a search, not a seed sweep (give seeds)")
    study = study_spec.open()
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return {int(t.params["seed"]): Path(t.user_attrs["run_dir"]) for t in sorted(done, key=lambda t: t.number)}
