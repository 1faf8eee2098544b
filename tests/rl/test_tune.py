"""tune.py: search spaces, tiny studies on each storage, pruning, resume, kills, best.yml, PostgreSQL workers."""

import glob
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pytest
import yaml
from conftest import QUIET_ENV, ROOT, run_script

from segway_gym.errors import ConfigError
from segway_gym.rl import runs
from segway_gym.rl.hyperparams import complete, load_hyperparams
from segway_gym.rl.search_space import centre, get_path, load_space, parse_dimension, set_path
from segway_gym.rl.study_report import hyperparameter_file, python_dict, summarize
from segway_gym.rl.tuning import Study, sweep_runs, trial_value, work

pytestmark = pytest.mark.slow  # studies of training runs, killed workers, a PostgreSQL server

TINY = ["--timesteps", "768", "--set", "eval_freq:256", "eval_episodes:2", "n_envs:2", "n_steps:128",
        "batch_size:128"]


def tune(*args, timeout=300):
    return run_script("tune.py", *args, timeout=timeout, env=QUIET_ENV)


def states(storage, name):
    """The states of a study's trials, but those a worker gave up at once because another took the study's last
    place in the same moment (never trained: ``over_budget``)."""
    study = optuna.load_study(study_name=name, storage=storage)
    return [t.state.name for t in study.trials if not t.user_attrs.get("over_budget")], study


def journal(out: Path):
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(str(out / "study.log")))


def tiny_study(out, **kwargs):
    return Study(algo="ppo", env_id="Segway-v0", name="t", out=out, trials=kwargs.pop("trials", 2),
                 timesteps=512, overrides=["eval_freq:256", "eval_episodes:2", "n_envs:2", "n_steps:128",
                                           "batch_size:128"], sampler_seed=0, **kwargs)


# Search spaces -------------------------------------------------------------------------------------------------

def test_the_packaged_spaces_parse_and_contain_the_tuned_configs():
    for algo, env_id in (("ppo", "Segway-v0"), ("sac", "Segway-v0"), ("ppo_lstm", "Segway-v0"),
                         ("ppo_lstm", "SegwayRobust-v0")):
        space = load_space(algo, env_id)
        hp = complete(load_hyperparams(algo, env_id), algo)
        assert set(centre(space, hp)) == {dim.path for dim in space}, algo  # centred: the config lies inside
    assert {dim.path for dim in load_space("ppo", "SegwayRobust-v0")} == {d.path for d in load_space("ppo",
                                                                                                     "Segway-v0")}


@pytest.mark.parametrize(("spec", "kind"), [
    ({"low": 0.9, "high": 0.99}, "float"),
    ({"low": 1e-4, "high": 1e-2, "log": True, "schedule": "linear"}, "float"),
    ({"low": 1, "high": 8}, "int"),
    ({"choices": [64, 128]}, "choice"),
])
def test_dimensions(spec, kind):
    dim = parse_dimension("x", spec)
    assert (dim.choices is not None) == (kind == "choice") and dim.integer == (kind == "int")


@pytest.mark.parametrize(("spec", "message"), [
    ([1, 2], "expected a mapping"),
    ({"low": 1.0}, "low and high must be finite"),
    ({"low": 2.0, "high": 1.0}, "low must be below high"),
    ({"low": 0.0, "high": 1.0, "log": True}, "log scale needs low > 0"),
    ({"choices": []}, "non-empty list"),
    ({"choices": [{"a": 1}]}, "numbers, strings"),
    ({"low": 0.0, "high": 1.0, "schedule": "cosine"}, "schedule must be linear"),
    ({"low": 0.0, "high": 1.0, "typo": 3}, "unknown key"),
    ({"low": float("nan"), "high": 1.0}, "finite"),
])
def test_bad_dimensions_are_one_line_errors(spec, message):
    with pytest.raises(ConfigError, match=message):
        parse_dimension("gamma", spec)


def test_paths_reach_mappings_and_wrapper_arguments():
    hp = complete(load_hyperparams("ppo", "Segway-v0"), "ppo")
    set_path(hp, "policy_kwargs.log_std_init", -0.5)
    set_path(hp, "env_wrapper.ShapedReward.position_weight", 2.0)
    set_path(hp, "gamma", 0.99)
    assert get_path(hp, "policy_kwargs.log_std_init") == -0.5 and hp["gamma"] == 0.99
    assert get_path(hp, "env_wrapper.ShapedReward.position_weight") == 2.0
    with pytest.raises(ConfigError, match="no NoSuch env_wrapper entry"):
        set_path(hp, "env_wrapper.NoSuch.weight", 1.0)
    assert trial_value({"cost_ratio_to_lqr": 1.2, "success_rate": 0.9}) == pytest.approx(11.2)


def test_a_written_configuration_reads_back_in_train_py_and_rl_zoo(tmp_path):
    import torch

    hp = complete(load_hyperparams("sac", "Segway-v0"), "sac")
    path = tmp_path / "best.yml"
    path.write_text(yaml.safe_dump(hyperparameter_file("Segway-v0", hp), sort_keys=False))
    again = complete(load_hyperparams("sac", "Segway-v0", path), "sac")
    assert again == hp
    raw = yaml.safe_load(path.read_text())
    assert "eval_freq" not in raw["Segway-v0"] and raw["train.py"]["Segway-v0"]["eval_freq"] == 2000
    zoo = eval(raw["Segway-v0"]["policy_kwargs"], {"nn": torch.nn, "dict": dict})  # what RL Zoo does with it
    assert zoo["activation_fn"] is torch.nn.Tanh and zoo["features_extractor_kwargs"] == {"scale": [0.2, 0.05, 0.2,
                                                                                                     0.3]}
    assert python_dict({"activation_fn": "tanh"}) == "dict(activation_fn=nn.Tanh)"


# Studies on the journal storage ---------------------------------------------------------------------------------

def test_a_tiny_search_writes_best_yml_summary_and_plots_and_resumes(tmp_path):
    out = tmp_path / "study"
    result = tune("--algo", "ppo", "--trials", "2", "--study", "s", "--out", str(out), "--sampler-seed", "0", *TINY)
    assert result.returncode == 0, result.stderr
    assert "trial 0 (worker 0)" in result.stdout and "the configuration the space is centred on" in result.stdout
    for name in ("best.yml", "summary.md", "optimization_history.png", "param_importances.png"):
        assert (out / name).is_file(), name
    names, study = states(journal(out), "s")
    assert names == ["COMPLETE", "COMPLETE"] and study.trials[0].user_attrs["baseline"]
    again = tune("--algo", "ppo", "--trials", "3", "--study", "s", "--out", str(out), "--sampler-seed", "0", *TINY)
    assert again.returncode == 0, again.stderr
    names, study = states(journal(out), "s")
    assert names == ["COMPLETE"] * 3  # resumed: one more trial, not three
    assert "trial 2 (worker 0)" in again.stdout
    best = study.best_trial
    replay = subprocess.run([sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--hyperparams",
                             str(out / "best.yml"), "--out", str(tmp_path / "replay"), "--no-progress"],
                            capture_output=True, text=True, cwd=ROOT, env=QUIET_ENV, timeout=300)
    assert replay.returncode == 0, replay.stderr  # the best trial, as a ready file, to the digit
    rows = (tmp_path / "replay" / "evaluations.csv").read_text().splitlines()
    trial_rows = (Path(best.user_attrs["run_dir"]) / "evaluations.csv").read_text().splitlines()
    assert [r.split(",")[2:] for r in rows[1:]] == [r.split(",")[2:] for r in trial_rows[1:]]


def test_pruned_trials_stop_at_the_evaluation_that_pruned_them(tmp_path):
    spec = tiny_study(tmp_path, pruner=optuna.pruners.ThresholdPruner(upper=0.0), trials=2)
    assert work(spec, say=lambda message: None) == "done"
    study = spec.open()
    assert [t.state.name for t in study.trials] == ["PRUNED", "PRUNED"]
    for trial in study.trials:
        assert list(trial.intermediate_values) == [256]
        rows = (Path(trial.user_attrs["run_dir"]) / "evaluations.csv").read_text().splitlines()
        assert [row.split(",")[0] for row in rows[1:]] == ["256"]  # stopped there, not at 512
    assert summarize(spec)["best"] is None


def test_a_seed_sweep_runs_one_trial_per_seed(tmp_path):
    out = tmp_path / "sweep"
    result = tune("--algo", "ppo", "--seeds", "3", "5", "--study", "sweep", "--out", str(out), *TINY)
    assert result.returncode == 0, result.stderr
    assert "value per seed: 3: " in result.stdout and "; mean " in result.stdout
    assert not list(out.glob("*.png"))  # no importance plot of the seed
    _, study = states(journal(out), "sweep")
    assert sorted(t.params["seed"] for t in study.trials) == [3, 5]
    for trial in study.trials:
        config = yaml.safe_load((Path(trial.user_attrs["run_dir"]) / "config.yml").read_text())
        assert config["seed"] == trial.params["seed"]
    sweep = Study(algo="ppo", env_id="Segway-v0", name="sweep", out=out, trials=2, seeds=[3, 5])
    runs = sweep_runs(sweep)  # what the training benchmark reads
    assert sorted(runs) == [3, 5]
    assert all(yaml.safe_load((runs[seed] / "config.yml").read_text())["seed"] == seed for seed in runs)
    with pytest.raises(ValueError, match="not a seed sweep"):
        sweep_runs(Study(algo="ppo", env_id="Segway-v0", name="sweep", out=out, trials=2))
    clash = tune("--algo", "sac", "--seeds", "3", "--study", "sweep", "--out", str(out), *TINY)
    assert clash.returncode == 2 and "was made for" in clash.stderr


@pytest.mark.parametrize(("args", "message"), [
    (["--trials", "2", "--set", "batch_size:0"], "batch_size"),
    (["--trials", "2", "--hyperparams", "/nonexistent.yml"], "no such hyperparameter file"),
    (["--trials", "2", "--algo", "td3"], "has no search space"),
    (["--trials", "2", "--seed", "-1"], "--seed must be an integer in [0, 4294967295]"),
    (["--seeds", "-1"], "--seeds must be an integer in [0, 4294967295]"),
    (["--seeds", "3", "4294967296"], "--seeds must be an integer in [0, 4294967295]"),
    (["--trials", "2", "--env-kwargs", "tilt_limit:5"], "tilt_limit must be a finite number"),
    (["--trials", "2", "--study", ""], "--study must be a name"),
    (["--trials", "2", "--study", "two\nlines"], "--study must be a name"),
    (["--trials", "2", "--storage", "nosuchdialect://x"], "--storage nosuchdialect://x"),
    (["--trials", "2", "--storage", "postgresql+psycopg://me:secret@127.0.0.1:1/db"], "--storage postgresql"),
    (["--trials", "2", "--storage", "sqlite:///:memory:"], "an in-memory SQLite database"),
    (["--trials", "2", "--storage", "sqlite://"], "an in-memory SQLite database"),
])
def test_bad_studies_are_one_line_errors_before_any_trial(tmp_path, args, message):
    base = ["--algo", "ppo", "--study", "bad", "--out", str(tmp_path / "bad")]
    if "--algo" in args:
        base = base[2:]
    if "--study" in args:
        base = [item for item in base if item not in ("--study", "bad")]
    result = tune(*base, *args, timeout=120)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "secret" not in result.stderr
    assert not (tmp_path / "bad" / "trials").exists()  # refused before the first trial


def test_a_study_whose_trials_keep_failing_stops_and_says_why(tmp_path):
    # Every point of this space is a bad configuration, which only a trial finds: once it has sampled it.
    data = yaml.safe_load((ROOT / "segway_gym" / "hyperparams" / "ppo.yml").read_text())
    data["search"] = {"Segway-v0": {"n_epochs": {"choices": [0]}}}
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump(data))
    result = tune("--algo", "ppo", "--trials", "50", "--study", "failing", "--out", str(tmp_path / "out"),
                  "--hyperparams", str(path), *TINY, timeout=120)
    assert result.returncode == 1, (result.stdout, result.stderr)
    assert "the last 3 trials failed in a row" in result.stdout
    assert "n_epochs must be a positive integer" in result.stdout
    assert "trials keep failing" in result.stderr
    names, _ = states(journal(tmp_path / "out"), "failing")
    assert names == ["FAIL"] * 3


def test_a_signal_as_a_trial_ends_stops_the_worker_there(tmp_path, monkeypatch):
    # The moment after a trial's run has stopped checking for signals: its final model being saved.
    import os

    from segway_gym.rl import experiment

    save_model = experiment.save_model

    def save_then_interrupt(*args, **kwargs):
        save_model(*args, **kwargs)
        if args[-1].name == "model.zip":
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(experiment, "save_model", save_then_interrupt)
    study = tiny_study(tmp_path / "out", trials=3)
    assert work(study, 0, lambda line: None) == "interrupted"
    names, _ = states(journal(tmp_path / "out"), "t")
    assert names == ["COMPLETE"]  # the trial that ended counts; no other started


def test_two_workers_asking_for_the_last_place_at_once_keep_the_budget():
    """Both saw one place left and both asked: the later trial gives its place up; a queued one never does."""
    from segway_gym.rl.tuning import over_budget

    study = optuna.create_study()
    first, second = study.ask(), study.ask()
    assert not over_budget(study, first.number, 1) and over_budget(study, second.number, 1)
    assert not over_budget(study, second.number, 2)
    study.enqueue_trial({"x": 1.0})
    queued = study.ask()
    assert not over_budget(study, queued.number, 1)  # the queue counts in the budget: it is never given up


def test_a_requeued_centre_trial_stays_the_centre():
    from segway_gym.rl.tuning import requeue

    study = optuna.create_study()
    study.enqueue_trial({"x": 1.0}, user_attrs={"baseline": True})
    trial = study.ask()
    trial.suggest_float("x", 0.0, 2.0)
    trial.set_user_attr("run_dir", "/tmp/somewhere")
    requeue(study, study.tell(trial, state=optuna.trial.TrialState.FAIL))
    retry = study.ask()
    assert retry.user_attrs["baseline"] and retry.user_attrs["retry_of"] == 0
    assert retry.user_attrs["resume_from"] == "/tmp/somewhere"


def _children(pid):
    return [int(p) for p in subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()]


def _wait_for(condition, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if condition():
            return True
        time.sleep(0.2)
    return False


def test_a_killed_worker_loses_only_its_trial_and_ctrl_c_resumes(tmp_path):
    out = tmp_path / "kill"
    args = ["--algo", "ppo", "--trials", "4", "--study", "k", "--out", str(out), "--workers", "2", "--pruner",
            "none", "--timesteps", "4096", "--set", "eval_freq:512", "eval_episodes:2", "n_envs:2", "n_steps:128",
            "batch_size:128"]
    process = subprocess.Popen([sys.executable, str(ROOT / "tune.py"), *args], cwd=ROOT, env=QUIET_ENV,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    # Wait until a worker has a trial with a checkpoint, then kill that worker outright.
    assert _wait_for(lambda: glob.glob(str(out / "trials" / "trial_*" / "checkpoints" / "rolling_*_steps.zip")))
    workers = [pid for pid in _children(process.pid) if "spawn_main" in Path(f"/proc/{pid}/cmdline").read_text()]
    assert len(workers) == 2
    os.kill(workers[0], signal.SIGKILL)
    time.sleep(1.0)
    os.killpg(process.pid, signal.SIGINT)  # then Ctrl-C: the other worker checkpoints and stops
    stdout, stderr = process.communicate(timeout=300)
    names, study = states(journal(out), "k")
    assert "FAIL" in names and "RUNNING" not in names, (names, stdout, stderr)
    resumed = tune(*args)
    assert resumed.returncode == 0, resumed.stderr + resumed.stdout
    names, study = states(journal(out), "k")
    complete_trials = [t for t in study.trials if t.state.name == "COMPLETE"]
    assert len(complete_trials) == 4 and set(names) <= {"COMPLETE", "FAIL"}
    retries = [t for t in study.trials if "retry_of" in t.user_attrs]
    assert retries and all(t.user_attrs["resume_from"] for t in retries)
    for trial in retries:  # the retry continued the failed trial's run folder, where it had a checkpoint
        failed = study.trials[trial.user_attrs["retry_of"]]
        assert failed.state.name == "FAIL" and trial.params == failed.params
        if trial.user_attrs["run_dir"] != failed.user_attrs["run_dir"]:  # killed before its first checkpoint:
            assert not runs.checkpoints(Path(failed.user_attrs["run_dir"]))  # the retry starts in a folder of its own


# PostgreSQL --------------------------------------------------------------------------------------------------

def _postgres_bin():
    found = shutil.which("initdb")
    if found:
        return Path(found).resolve().parent
    candidates = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return Path(candidates[-1]).parent if candidates else None


@pytest.fixture(scope="module")
def postgres():
    """A PostgreSQL server of our own: initdb and pg_ctl into a temporary folder, a Unix socket only, run as
    an unprivileged user when the tests run as root (PostgreSQL refuses root)."""
    pytest.importorskip("psycopg")
    bin_dir = _postgres_bin()
    if bin_dir is None:
        if os.environ.get("SEGWAY_REQUIRE_POSTGRES"):
            pytest.fail("PostgreSQL's server is not installed (.ci/run installs it)")
        pytest.skip("PostgreSQL's server is not installed (apt-get install postgresql)")
    # Under /tmp itself: pytest's own temporary folders are closed to the unprivileged user.
    folder = Path(tempfile.mkdtemp(prefix="segway-gym-postgres-"))
    data, sockets = folder / "data", folder / "sockets"
    sockets.mkdir()
    prefix = []
    if os.geteuid() == 0:
        user = pwd.getpwnam("nobody")
        for path in (folder, sockets):
            os.chown(path, user.pw_uid, user.pw_gid)
        prefix = ["runuser", "-u", "nobody", "--"]
    with socket.socket() as probe:  # a free port number (the server listens only on its Unix socket)
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    subprocess.run([*prefix, str(bin_dir / "initdb"), "-D", str(data), "-U", "postgres", "--auth=trust",
                    "--no-sync"], check=True, capture_output=True, cwd=folder)
    subprocess.run([*prefix, str(bin_dir / "pg_ctl"), "-D", str(data), "-l", str(folder / "server.log"), "-w",
                    "-o", f"-k {sockets} -p {port} -c listen_addresses='' -c fsync=off", "start"],
                   check=True, capture_output=True, cwd=folder)
    try:
        yield f"postgresql+psycopg://postgres@/postgres?host={sockets}&port={port}"
    finally:
        subprocess.run([*prefix, str(bin_dir / "pg_ctl"), "-D", str(data), "-m", "fast", "stop"],
                       capture_output=True, cwd=folder)
        shutil.rmtree(folder, ignore_errors=True)


def test_two_workers_share_a_postgresql_study(postgres, tmp_path):
    out = tmp_path / "pg"
    result = tune("--algo", "ppo", "--trials", "4", "--study", "pg", "--out", str(out), "--workers", "2",
                  "--storage", postgres, "--pruner", "none", "--sampler-seed", "0", *TINY)
    assert result.returncode == 0, result.stderr + result.stdout
    storage = optuna.storages.RDBStorage(postgres)
    try:
        check_shared_study(*states(storage, "pg"), result.stdout)
    finally:  # close the pooled connections here: left to the garbage collector, they warn in a later test
        storage.engine.dispose()


def check_shared_study(names, study, stdout):
    assert names == ["COMPLETE"] * 4  # every trial recorded once, none lost
    assert sorted(t.number for t in study.trials) == [0, 1, 2, 3]
    folders = sorted(Path(t.user_attrs["run_dir"]).name for t in study.trials)
    assert folders == [f"trial_{n:04d}" for n in range(4)]
    assert {line.split(" (worker ")[1][0] for line in stdout.splitlines() if line.startswith("trial ")} \
        == {"0", "1"}  # both workers ran trials
    # The best trial is the one a single worker would report for the same trials.
    single = optuna.create_study(direction="minimize")
    for trial in study.trials:
        single.add_trial(trial)
    assert single.best_trial.number == study.best_trial.number
    assert study.best_trial.value == min(t.value for t in study.trials)
