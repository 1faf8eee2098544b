"""Runs that lose nothing: resume, kill -9, locks, replays, and the one-line refusals of train.py and evaluate.py.

Each defect of the issue that asked for this has a test here, reproduced with short budgets.
"""

import contextlib
import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import QUIET_ENV, run_script, start_script

pytestmark = pytest.mark.slow  # training runs that are signalled, killed and resumed

PPO_FAST = ["--algo", "ppo", "--n-envs", "4", "--set", "n_steps:128", "batch_size:256", "--eval-freq", "1024",
            "--eval-episodes", "3", "--no-progress"]
SAC_FAST = ["--algo", "sac", "--set", "learning_starts:100", "batch_size:64", "gradient_steps:1",
            "--eval-freq", "500", "--eval-episodes", "2", "--no-progress"]


def script(name, *args, timeout=300):
    return run_script(name, *args, timeout=timeout, env=QUIET_ENV)


def start(*args):
    return start_script("train.py", *args, env=QUIET_ENV)


def rows(path):
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def wait_for(predicate, timeout=120):
    deadline = time.time() + timeout
    while not predicate():
        assert time.time() < deadline, "timed out"
        time.sleep(0.05)


def monitor_lines(out):
    return {p.name: len(p.read_text().splitlines()) for p in (out / "monitor").rglob("*monitor.csv")}


def check_nothing_lost(out, before_rows, before_monitor, n_timesteps):
    """After a resume: every log grew, evaluations are in step order, the best record never fell."""
    evaluations = rows(out / "evaluations.csv")
    steps = [int(float(r["timesteps"])) for r in evaluations]
    assert steps == sorted(steps) and len(set(steps)) == len(steps), steps
    kept = [r["timesteps"] for r in evaluations] + [r["timesteps"] for r in rows(out / "evaluations_abandoned.csv")]
    assert all(r["timesteps"] in kept for r in before_rows)  # nothing that was logged is gone
    after = monitor_lines(out)
    assert all(after.get(name, 0) >= count for name, count in before_monitor.items())  # no monitor file shrank
    record = yaml.safe_load((out / "best.yml").read_text())
    all_rows = before_rows + evaluations
    best = max((float(r["success_rate"]), float(r["mean_return"])) for r in all_rows)
    assert tuple(record["score"]) >= best  # the best model is the best ever evaluated
    from stable_baselines3 import PPO, SAC

    config = yaml.safe_load((out / "config.yml").read_text())
    cls = {"ppo": PPO, "sac": SAC}[config["algo"]]
    assert cls.load(out / "model.zip", device="cpu").num_timesteps >= n_timesteps


@pytest.mark.parametrize("fast, total, kill_after_rows", [(PPO_FAST, 6144, 1), (PPO_FAST, 6144, 3),
                                                          (SAC_FAST, 2500, 2)])
def test_kill_minus_9_then_resume_loses_nothing(tmp_path, fast, total, kill_after_rows):
    out = tmp_path / "run"
    process = start(*fast, "--timesteps", str(total), "--out", str(out))
    wait_for(lambda: len(rows(out / "evaluations.csv")) >= kill_after_rows or process.poll() is not None)
    time.sleep(0.3 * kill_after_rows)  # somewhere between two evaluations
    ended_by_itself = process.poll()
    process.send_signal(signal.SIGKILL)
    _, stderr = process.communicate()
    before_rows, before_monitor = rows(out / "evaluations.csv"), monitor_lines(out)
    # Once seen failing under load (no run.lock): say how the run ended, to tell a race from a crash.
    assert (out / "run.lock").exists() and list((out / "checkpoints").glob("rolling_*_steps.zip")), (
        f"ended by itself: {ended_by_itself}, rows {len(before_rows)}, stderr: {stderr[-2000:]}")
    result = script("train.py", "--resume", str(out), "--no-progress")
    assert result.returncode == 0, result.stderr
    check_nothing_lost(out, before_rows, before_monitor, total)


def test_kill_before_the_first_evaluation_still_resumes(tmp_path):
    out = tmp_path / "run"
    process = start(*PPO_FAST, "--timesteps", "4096", "--eval-freq", "100000", "--out", str(out))
    wait_for(lambda: list((out / "checkpoints").glob("rolling_0_steps.zip")) or process.poll() is not None)
    process.send_signal(signal.SIGKILL)
    process.wait()
    result = script("train.py", "--resume", str(out), "--no-progress", "--timesteps", "2048")
    assert result.returncode == 0, result.stderr
    assert (out / "model.zip").is_file()


def test_a_resume_back_past_every_evaluation_leaves_a_log_that_takes_the_next(tmp_path):
    """Killed between its first evaluation and that evaluation's checkpoint, a run resumes from an earlier one:
    every row goes to the abandoned log, and the emptied log reads as no rows and takes the resumed run's."""
    from segway_gym.rl.folder import RunFolder

    folder = RunFolder(tmp_path)
    folder.append_evaluation({"timesteps": 8192, "mean_return": 1.0})
    assert folder.abandon_after(0) == 1
    assert folder.evaluations() == []
    assert [row["timesteps"] for row in folder.evaluations("evaluations_abandoned.csv")] == ["8192"]
    folder.append_evaluation({"timesteps": 8192, "mean_return": 2.0})
    assert folder.evaluations() == [{"timesteps": "8192", "mean_return": "2.0"}]


def test_a_folder_killed_before_its_config_can_be_trained_into(tmp_path):
    out = tmp_path / "run"
    (out / "monitor").mkdir(parents=True)  # what a run leaves when killed while building
    (out / "run.lock").write_text("")
    result = script("train.py", *PPO_FAST, "--timesteps", "512", "--out", str(out))
    assert result.returncode == 0, result.stderr


def test_resume_with_fewer_steps_keeps_the_best_model_and_the_logs(tmp_path):
    """The issue's reproduction: kill after an evaluation, then --resume --timesteps below what was done."""
    out = tmp_path / "run"
    process = start(*PPO_FAST, "--timesteps", "100000", "--out", str(out))
    wait_for(lambda: len(rows(out / "evaluations.csv")) >= 4)
    process.send_signal(signal.SIGKILL)
    process.wait()
    best_before = (out / "best_model.zip").read_bytes()
    before_rows, before_monitor = rows(out / "evaluations.csv"), monitor_lines(out)
    result = script("train.py", "--resume", str(out), "--timesteps", "2048", "--no-progress")
    assert result.returncode == 0, result.stderr
    assert "nothing to train" in result.stdout
    assert (out / "best_model.zip").read_bytes() == best_before  # not replaced by a worse model
    steps = [int(r["timesteps"]) for r in rows(out / "evaluations.csv")]
    assert steps == sorted(set(steps))
    assert all(monitor_lines(out).get(k, 0) >= v for k, v in before_monitor.items())
    assert len(rows(out / "evaluations.csv")) + len(rows(out / "evaluations_abandoned.csv")) >= len(before_rows)


def test_sac_resume_keeps_its_replay_buffer(tmp_path):
    out = tmp_path / "sac"
    process = start(*SAC_FAST, "--timesteps", "100000", "--out", str(out))
    wait_for(lambda: len(rows(out / "evaluations.csv")) >= 2)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0 and "stopped by signal" in stdout, stderr
    from segway_gym.rl import runs
    from segway_gym.rl.builders import build
    from segway_gym.rl.folder import RunFolder

    folder = RunFolder(out)
    steps, newest = runs.checkpoints(out)[0]
    assert runs.replay_buffer_path(newest).is_file()
    model, venv = build(folder.read_config(), folder, folder.next_segment(), newest)
    # The buffer holds one row per vector step, a transition for each of the n_envs envs.
    n_envs = model.n_envs
    assert model.num_timesteps == steps and model.replay_buffer.size() * n_envs >= steps - n_envs
    venv.close()


def test_a_second_train_py_in_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    first = start(*PPO_FAST, "--timesteps", "10000000", "--out", str(out))
    try:
        wait_for(lambda: (out / "config.yml").exists())
        second = script("train.py", "--resume", str(out), "--no-progress")
        assert second.returncode == 2 and "another train.py is working in this folder" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
        third = script("train.py", *PPO_FAST, "--out", str(out))
        assert third.returncode == 2 and "already holds a run" in third.stderr
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=120)
    assert first.returncode == 0


def test_repeated_set_flags_accumulate(tmp_path):
    out = tmp_path / "run"
    result = script("train.py", *PPO_FAST, "--timesteps", "512", "--out", str(out),
                    "--set", "gamma:0.5", "--set", "n_epochs:3")
    assert result.returncode == 0, result.stderr
    hp = yaml.safe_load((out / "config.yml").read_text())["hyperparams"]
    assert hp["gamma"] == 0.5 and hp["n_epochs"] == 3 and hp["n_steps"] == 128
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip", device="cpu")
    assert model.gamma == 0.5 and model.n_epochs == 3


def test_a_run_replays_from_its_config_to_the_digit(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    result = script("train.py", *PPO_FAST, "--timesteps", "3072", "--out", str(first), "--seed", "3")
    assert result.returncode == 0, result.stderr
    replay = script("train.py", "--hyperparams", str(first / "config.yml"), "--out", str(second), "--no-progress")
    assert replay.returncode == 0, replay.stderr
    config_a, config_b = (yaml.safe_load((d / "config.yml").read_text()) for d in (first, second))
    for key in ("algo", "env_id", "env_kwargs", "seed", "hyperparams"):
        assert config_a[key] == config_b[key], key

    def metrics(folder):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows(folder / "evaluations.csv")]

    assert metrics(first) == metrics(second) and len(metrics(first)) == 3  # 1024, 2048, 3072 (the final one)


def test_missing_vecnormalize_statistics_are_refused(tmp_path):
    out = tmp_path / "run"
    result = script("train.py", "--algo", "ppo", "--timesteps", "1024", "--out", str(out), "--no-progress",
                    "--set", "policy:MlpPolicy", "normalize:true", "n_steps:256", "--eval-freq", "512",
                    "--eval-episodes", "2")
    assert result.returncode == 0, result.stderr
    for stats in out.rglob("*vecnormalize.npz"):  # the arrays evaluation reads: the pickle alone is not read
        stats.unlink()
    pickled = script("evaluate.py", str(out / "best_model.zip"), "--episodes", "2", "--no-plots")
    assert pickled.returncode != 0 and "as a pickle only (best_model_vecnormalize.pkl)" in pickled.stderr
    assert "--trust-pickle" in pickled.stderr and len(pickled.stderr.strip().splitlines()) == 1
    trusted = script("evaluate.py", str(out / "best_model.zip"), "--episodes", "2", "--no-plots", "--trust-pickle")
    assert trusted.returncode == 0, trusted.stderr
    for stats in out.rglob("*vecnormalize.pkl"):
        stats.unlink()
    evaluated = script("evaluate.py", str(out / "best_model.zip"), "--episodes", "2", "--no-plots")
    assert evaluated.returncode != 0 and "best_model_vecnormalize.npz is missing" in evaluated.stderr
    assert len(evaluated.stderr.strip().splitlines()) == 1
    resumed = script("train.py", "--resume", str(out), "--timesteps", "2048", "--no-progress")
    assert resumed.returncode != 0 and "is missing" in resumed.stderr and "Traceback" not in resumed.stderr


def test_a_damaged_checkpoint_falls_back_to_the_previous_one(tmp_path):
    out = tmp_path / "run"
    process = start(*PPO_FAST, "--timesteps", "100000", "--out", str(out))
    wait_for(lambda: len(rows(out / "evaluations.csv")) >= 3)
    process.send_signal(signal.SIGKILL)
    process.wait()
    from segway_gym.rl import runs

    (newest_steps, newest), (older_steps, _) = runs.checkpoints(out)[:2]
    newest.write_bytes(b"PK\x03\x04 not really a zip")
    result = script("train.py", "--resume", str(out), "--timesteps", str(older_steps + 1024), "--no-progress")
    assert result.returncode == 0, result.stderr
    assert f"{newest.name} cannot be loaded" in result.stdout and f"resuming at step {older_steps}" in result.stdout


def test_evaluate_scores_a_model_on_its_own_run_task_and_refuses_a_mix(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out, kwargs in ((a, ["dt:0.02", "tilt_limit:0.3"]), (b, [])):
        extra = ["--env-kwargs", *kwargs] if kwargs else []
        result = script("train.py", *PPO_FAST, "--timesteps", "1024", "--out", str(out), *extra)
        assert result.returncode == 0, result.stderr
    checkpoint = sorted((a / "checkpoints").glob("rolling_*_steps.zip"))[-1]
    evaluated = script("evaluate.py", str(checkpoint), "--episodes", "2", "--no-plots", "--out", str(tmp_path / "e"))
    assert evaluated.returncode == 0, evaluated.stderr
    data = json.loads((tmp_path / "e" / "results.json").read_text())
    assert data["env_kwargs"]["dt"] == 0.02 and data["env_kwargs"]["tilt_limit"] == 0.3
    mixed = script("evaluate.py", str(a / "best_model.zip"), str(b / "best_model.zip"), "--episodes", "2")
    assert mixed.returncode != 0 and "different tasks" in mixed.stderr and len(mixed.stderr.splitlines()) == 1
    wrong = script("evaluate.py", str(b / "best_model.zip"), "--algo", "a2c", "--episodes", "2")
    assert wrong.returncode != 0 and "saved by PPO, not A2C" in wrong.stderr


@pytest.mark.parametrize(
    "args, message",
    [(["--set", "eval_freq:abc"], "eval_freq must be a positive integer"),
     (["--set", "n_timesteps:abc"], "n_timesteps must be a positive integer"),
     (["--set", "learning_rate:abc"], "learning_rate must be a positive number or lin_<number>"),
     (["--set", "learning_rate:lin_x"], "expected lin_<number>"),
     (["--set", "batch_size:0"], "batch_size must be a positive integer"),
     (["--set", "policy:CnnPolicy"], "PPO on a Segway env takes one of"),
     (["--set", "policy_kwargs:[1,2]"], "policy_kwargs must be a mapping"),
     (["--set", "normalize:3"], "normalize must be"),
     (["--set", "gamma"], "expected key:value"),
     (["--hyperparams", "{dir}"], "is a folder, not a hyperparameter file"),
     (["--threads", "0"], "--threads must be a positive integer")],
)
def test_bad_settings_are_one_line_refusals(args, message, tmp_path):
    args = [a.replace("{dir}", str(tmp_path)) for a in args]
    budget = [] if any("n_timesteps" in a for a in args) else ["--timesteps", "100"]  # --timesteps would override it
    result = script("train.py", "--algo", "ppo", *budget, "--out", str(tmp_path / "run"), *args)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not (tmp_path / "run" / "config.yml").exists()


@pytest.mark.parametrize("content, message", [("algo: ppo\nenv_id: [unclosed\n", "not valid YAML"),
                                              ("algo: ppo\nenv_id: Segway-v0\n", "needs 'hyperparams'"),
                                              ("- just a list\n", "must be a mapping")])
def test_resume_refuses_a_malformed_config_in_one_line(tmp_path, content, message):
    (tmp_path / "config.yml").write_text(content)
    result = script("train.py", "--resume", str(tmp_path))
    assert result.returncode == 2 and message in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_a_stray_evaluations_file_and_a_bad_entry_are_refused(tmp_path):
    (tmp_path / "evaluations.csv").write_text("timesteps,mean_return\n100,5\n")
    result = script("train.py", *PPO_FAST, "--out", str(tmp_path))
    assert result.returncode == 2 and "holds another run's files (evaluations.csv)" in result.stderr
    assert (tmp_path / "evaluations.csv").read_text() == "timesteps,mean_return\n100,5\n"
    bad = tmp_path / "bad.yml"
    bad.write_text("Segway-v0: [1, 2]\n")
    result = script("train.py", "--algo", "ppo", "--hyperparams", str(bad), "--out", str(tmp_path / "x"))
    assert result.returncode == 2 and "the hyperparameters for 'Segway-v0' must be a mapping" in result.stderr


def test_ctrl_c_during_start_up_is_one_line(tmp_path):
    process = start(*PPO_FAST, "--out", str(tmp_path / "run"))
    time.sleep(1.0)  # importing torch and stable-baselines3, or building the env
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    if "stopped by signal" in stdout:  # the machine was fast: it was already training, and stopped cleanly
        assert process.returncode == 0
        return
    assert process.returncode == 130 and "interrupted while starting" in stderr, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args, message", [
    (["--roa-max-rate", "nan"], "--roa-max-rate must be a number in (0, 100]"),
    (["--roa-max-rate", "1e308"], "--roa-max-rate must be a number in (0, 100]"),  # printed 1681 starts
    (["--roa-grid", "1"], "--roa-grid must be in [2, 101]"),
    (["--roa-grid", "100000"], "--roa-grid must be in [2, 101]"),  # a MemoryError
    (["--episodes", "100000000"], "--episodes must be in [1, 10000]"),  # killed at 24 GB
])
def test_evaluate_refuses_bad_map_settings_and_sizes_in_one_line_before_running(args, message, capsys):
    from segway_gym.cli import evaluate

    with pytest.raises(SystemExit) if args[0] == "--episodes" else contextlib.nullcontext():
        assert evaluate.main(["lqr", "--episodes", "2", *args]) == 2
    error = capsys.readouterr().err
    assert message in error.strip().splitlines()[-1] and "Traceback" not in error  # argparse's usage before it


def test_the_lock_is_released_when_its_holder_dies(tmp_path):
    from segway_gym.errors import ConfigError
    from segway_gym.rl.folder import RunLock

    code = f"from segway_gym.rl.folder import RunLock; l = RunLock({str(tmp_path)!r}).__enter__(); " \
           f"print('locked', flush=True); import time; time.sleep(60)"
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                              env={**os.environ, **QUIET_ENV})
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(ConfigError, match="another train.py"):
        RunLock(tmp_path).__enter__()
    holder.kill()
    holder.wait()
    with RunLock(tmp_path):  # the kernel dropped the dead process's lock
        pass


def test_a_signal_is_a_flag_that_no_bare_except_can_swallow_and_reaches_the_run():
    from segway_gym.rl.signals import StopOnSignal

    before = signal.getsignal(signal.SIGINT)
    with StopOnSignal() as startup:
        try:  # what a library's optional import does; a KeyboardInterrupt raised in here would be lost
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
        except:  # noqa: E722
            pass
        assert startup.received == signal.SIGINT
        with StopOnSignal() as run:  # the run's own block starts with what start-up received
            assert run.received == signal.SIGINT
    with StopOnSignal() as outer:
        with StopOnSignal():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
        assert outer.received == signal.SIGTERM  # and hands back what it received
    assert signal.getsignal(signal.SIGINT) is before


# What a new user broke (resume options, damaged folders, full disks) -------------------------------------------

@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    result = script("train.py", *PPO_FAST, "--timesteps", "2048", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


def copy_of(run, tmp_path):
    import shutil

    return Path(shutil.copytree(run, tmp_path / "run"))


def one_line(result):
    return result.stderr.strip().splitlines() if result.stderr.strip() else [""]


def test_resume_refuses_what_would_change_the_run_and_takes_what_may(finished_run, tmp_path):
    run = copy_of(finished_run, tmp_path)
    before = (run / "evaluations.csv").read_text()
    result = script("train.py", "--resume", str(run), "--algo", "sac", "--env", "SegwayRobust-v0", "--set",
                    "learning_rate:abc", "batch_size:0", "--seed", "9", "--n-envs", "7", "--eval-freq", "5")
    assert result.returncode == 2 and len(one_line(result)) == 1, result.stderr
    for part in ("--algo sac", "--env SegwayRobust-v0", "--set learning_rate:", "--set batch_size:", "--seed 9",
                 "--n-envs 7", "--eval-freq 5", "may change only --timesteps, --threads and --device"):
        assert part in result.stderr, part
    assert (run / "evaluations.csv").read_text() == before  # nothing trained
    for args, message in ((["--timesteps", "-5"], "--timesteps must be a positive integer"),
                          (["--threads", "0"], "--threads must be a positive integer"),
                          (["--device", "tpu9"], "--device 'tpu9': not a device torch knows")):
        bad = script("train.py", "--resume", str(run), *args)
        assert bad.returncode == 2 and message in bad.stderr and len(one_line(bad)) == 1, bad.stderr
    same = script("train.py", "--resume", str(run), "--algo", "ppo", "--seed", "0", "--n-envs", "4",
                  "--timesteps", "3072", "--threads", "1", "--no-progress")
    assert same.returncode == 0, same.stderr
    rows = list(csv.DictReader(open(run / "evaluations.csv")))
    assert int(float(rows[-1]["timesteps"])) == 3072
    old = [float(r["wall_time_s"]) for r in csv.DictReader(io.StringIO(before))]
    assert float(rows[-1]["wall_time_s"]) > max(old)  # the clock goes on from where the run was


@pytest.mark.parametrize("damage, message", [
    ("evaluations_bytes", "not a CSV log of evaluations"),
    ("evaluations_step", "timesteps 'lots' is not a number of steps"),
    ("evaluations_header", "its header has no 'timesteps' column"),
    ("evaluations_cut", "columns (cut short or joined)"),
    ("config_bytes", "config.yml: not valid YAML"),
    ("config_seed", "seed must be an integer in [0, 4294967295]"),
    ("config_threads", "threads must be a positive integer"),
    ("config_device", "device 'tpu9': not a device torch knows"),
])
def test_a_damaged_run_folder_is_a_one_line_refusal_on_resume(finished_run, tmp_path, damage, message):
    run = copy_of(finished_run, tmp_path)
    evaluations, config = run / "evaluations.csv", run / "config.yml"
    if damage == "evaluations_bytes":
        evaluations.write_bytes(os.urandom(2000))
    elif damage == "evaluations_step":
        evaluations.write_text(evaluations.read_text().replace("\n1024,", "\nlots,", 1))
    elif damage == "evaluations_header":
        evaluations.write_text(evaluations.read_text().replace("timesteps", "steps", 1))
    elif damage == "evaluations_cut":
        evaluations.write_text(evaluations.read_text()[:-40])  # mid-row, as a cut file would end
    elif damage == "config_bytes":
        config.write_bytes(b"\xff\xfe" + os.urandom(500))
    else:
        key, value = {"config_seed": ("seed", "zero"), "config_threads": ("threads", 0),
                      "config_device": ("device", "tpu9")}[damage]
        data = yaml.safe_load(config.read_text())
        data[key] = value
        config.write_text(yaml.safe_dump(data))
    before = evaluations.read_bytes()
    result = script("train.py", "--resume", str(run), "--timesteps", "4096")
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(one_line(result)) == 1 and "Traceback" not in result.stderr
    assert evaluations.read_bytes() == before  # nothing glued on, nothing rewritten


@pytest.mark.parametrize("how", ["replay", "resume"])
def test_a_config_that_names_a_module_imports_nothing(finished_run, tmp_path, how):
    """Gymnasium imports the module before a ':' in an env id: from a run's config.yml (a replay with
    --hyperparams, or --resume with the SB3 subprocess envs) such an id is refused in one line, unimported."""
    run = copy_of(finished_run, tmp_path)
    (tmp_path / "evil.py").write_text('print("EVIL MODULE RAN")\n')
    config = yaml.safe_load((run / "config.yml").read_text())
    config["env_id"] = "evil:Segway-v0"
    if how == "resume":
        config["vec_env"] = "subproc"
    (run / "config.yml").write_text(yaml.safe_dump(config))
    args = (["--hyperparams", str(run / "config.yml"), "--vec-env", "dummy", "--out", str(tmp_path / "replay"),
             "--timesteps", "512"] if how == "replay" else ["--resume", str(run), "--timesteps", "4096"])
    result = run_script("train.py", *args, env={**QUIET_ENV, "PYTHONPATH": str(tmp_path)}, cwd=tmp_path)
    assert result.returncode == 2 and "EVIL MODULE RAN" not in result.stdout + result.stderr, result.stdout
    assert "env_id 'evil:Segway-v0' is not a registered env id" in result.stderr
    assert len(one_line(result)) == 1 and "Traceback" not in result.stderr


def test_an_unknown_device_is_refused_before_the_run_folder_is_made(tmp_path):
    out = tmp_path / "run"
    result = script("train.py", *PPO_FAST, "--timesteps", "1024", "--device", "tpu9", "--out", str(out))
    assert result.returncode == 2 and "--device 'tpu9'" in result.stderr and len(one_line(result)) == 1
    assert not out.exists()  # no monitor/, no run.lock left behind


def test_a_full_disk_is_one_line_and_leaves_no_temporary_file(tmp_path):
    import resource

    def small_disk():  # every write past 16 KB fails as on a full disk (EFBIG instead of ENOSPC)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (16_000, 16_000))

    out = tmp_path / "run"
    result = run_script("train.py", *PPO_FAST, "--timesteps", "1024", "--out", str(out), env=QUIET_ENV,
                        preexec_fn=small_disk)
    assert result.returncode == 2, result.stderr
    assert len(one_line(result)) == 1 and "Traceback" not in result.stderr
    assert "cannot write" in result.stderr and "File too large" in result.stderr and "--resume" in result.stderr
    assert not list(out.rglob(".*.tmp"))


def test_a_folder_the_run_cannot_write_is_one_line(tmp_path, monkeypatch):
    from segway_gym.errors import ConfigError
    from segway_gym.rl import folder

    def read_only(path, mode="r", *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(folder, "open", read_only, raising=False)
    with pytest.raises(ConfigError, match="cannot write there \\(Permission denied\\)"):
        folder.RunLock(tmp_path).__enter__()
