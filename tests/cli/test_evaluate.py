"""evaluate.py end to end, its metrics and its errors."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_script

from segway_gym.control.planar import baselines, evaluation
from segway_gym.envs.registration import ALL_ENV_IDS


def test_end_to_end_writes_every_file_with_the_schema(tmp_path):
    out = tmp_path / "results"
    result = run_script("evaluate.py", "lqr", "zero", "--episodes", "20", "--out", str(out), "--roa-grid", "11")
    assert result.returncode == 0, result.stderr
    assert "lqr" in result.stdout and "success" in result.stdout
    for name in ("results.json", "results.csv", "results.md", "trajectories.png", "returns.png",
                 "region_of_attraction.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    data = json.loads((out / "results.json").read_text())
    assert data["env_id"] == "Segway-v0" and data["episodes"] == 20 and data["seed"] == 0
    assert isinstance(data["env_kwargs"], dict)
    assert set(data["policies"]) == {"lqr", "zero"}
    for metrics in data["policies"].values():
        assert set(evaluation.METRICS) <= set(metrics)
        assert 0.0 <= metrics["success_rate"] <= 1.0
    assert data["policies"]["lqr"]["success_rate"] == 1.0
    assert data["policies"]["zero"]["success_rate"] == 0.0
    assert (out / "results.csv").read_text().splitlines()[0].startswith("policy,success_rate")


def test_same_seed_same_results(tmp_path):
    first = run_script("evaluate.py", "random", "--episodes", "5", "--out", str(tmp_path / "a"), "--no-plots")
    second = run_script("evaluate.py", "random", "--episodes", "5", "--out", str(tmp_path / "b"), "--no-plots")
    assert first.returncode == second.returncode == 0
    a = json.loads((tmp_path / "a" / "results.json").read_text())
    b = json.loads((tmp_path / "b" / "results.json").read_text())
    assert a == b


@pytest.mark.parametrize(
    "args, message",
    [(["nonsense"], "unknown policy 'nonsense'"),
     (["missing/model.zip"], "no such model file"),
     (["lqr", "--env-kwargs", "dt:-1"], "dt must be"),
     (["lqr", "--env-kwargs", "tilt_wieght:1"], "tilt_wieght"),
     (["lqr", "--seed", "-1"], "--seed must be an integer in [0, 4294967295]"),
     (["lqr", "--out", "/dev/null"], "--out /dev/null: not a folder that can be written"),
     (["lqr", "--env-kwargs", "tilt"], "--env-kwargs: expected key:value")],
)
def test_expected_mistakes_get_one_line_and_no_traceback(args, message):
    result = run_script("evaluate.py", *args)
    assert result.returncode != 0
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "success" not in result.stdout  # refused before any evaluation ran


def test_corrupt_and_foreign_zips_are_rejected(tmp_path):
    import zipfile

    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"not a zip at all")
    foreign = tmp_path / "foreign.zip"
    with zipfile.ZipFile(foreign, "w") as archive:
        archive.writestr("hello.txt", "hi")
    for path, message in ((corrupt, "not a zip file"), (foreign, "no 'data' entry")):
        result = run_script("evaluate.py", str(path), "--algo", "ppo")
        assert result.returncode != 0 and message in result.stderr and "Traceback" not in result.stderr


@pytest.mark.slow
def test_model_with_mismatched_spaces_is_rejected(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=64)
    model.save(tmp_path / "pendulum.zip")
    result = run_script("evaluate.py", str(tmp_path / "pendulum.zip"), "--algo", "ppo")
    assert result.returncode != 0
    assert "observes shape (3,)" in result.stderr and "Traceback" not in result.stderr


def test_settling_time_and_metrics_on_a_known_trajectory():
    r = evaluation.Rollouts(dt=0.01, max_steps=5, x=np.array([[0.0, 1.0, -2.0, 0.5, 0.0]]),
                            phi=np.array([[0.2, 0.05, 0.005, 0.0, 0.0]]), torque=np.full((1, 5), 3.0),
                            reward=np.full((1, 5), 0.5), cost=np.full((1, 5), 0.25), lengths=np.array([5]))
    assert evaluation.settling_times(r)[0] == pytest.approx(0.02)
    m = evaluation.summarize(r)
    assert m["success_rate"] == 1.0 and m["mean_return"] == 2.5 and m["max_abs_x"] == 2.0
    assert m["rms_torque"] == pytest.approx(3.0) and m["mean_cost"] == 0.25


def test_cost_terms_add_up_to_the_mean_cost():
    from segway_gym.envs.planar.reward import COST_TERMS

    starts = evaluation.start_states({}, 8, seed=3)
    metrics = evaluation.summarize(evaluation.rollout(baselines.baseline("lqr", {}), {}, starts, max_steps=200))
    assert all(metrics[term] >= 0 for term in COST_TERMS)
    assert sum(metrics[term] for term in COST_TERMS) == pytest.approx(metrics["mean_cost"], rel=1e-9)


@pytest.mark.slow
def test_robust_suite_end_to_end(tmp_path):
    out = tmp_path / "robust"
    result = run_script("evaluate.py", "lqr", "lqr_delay", "--suite", "robust", "--episodes", "4", "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name in ("robust.json", "robust.csv", "robust.md", "robust.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    data = json.loads((out / "robust.json").read_text())
    labels = [c["label"] for c in data["conditions"]]
    assert labels[0] == "nominal" and labels[-1] == "robust default"
    disturbances = {c["disturbance"] for c in data["conditions"]} - {"nominal", "robust default"}
    assert disturbances == {"body mass", "body length", "IMU noise", "sensor noise", "tilt bias", "motor lag", "delay",
                            "push", "robust, sensor", "robust, machines"}
    for disturbance in disturbances:
        assert sum(c["disturbance"] == disturbance for c in data["conditions"]) >= 3
    for label in labels:
        assert set(data["results"][label]) == {"lqr", "lqr_delay"}
    # Designed for the nominal machine, LQR falls behind the long delay; the delay-aware LQR does not.
    assert data["results"]["delay 8 steps"]["lqr"]["success_rate"] == 0.0
    assert data["results"]["delay 8 steps"]["lqr_delay"]["success_rate"] == 1.0


def test_suite_baselines_are_designed_for_the_nominal_machine():
    from segway_gym.control.common import Condition
    from segway_gym.control.planar import suite

    heavy = Condition("body mass", 300.0, "kg", {"params": {"body_mass": 300.0}})
    result = suite.run_suite({"lqr": "lqr"}, episodes=3, conditions=[heavy])
    nominal_gain_cost = result["results"]["body mass 300 kg"]["lqr"]["mean_cost"]
    heavy_lqr = baselines.baseline("lqr", {"params": {"body_mass": 300.0}})
    starts = evaluation.start_states({}, 3, 0)
    matched_cost = evaluation.summarize(evaluation.rollout(heavy_lqr, heavy.env_kwargs, starts))["mean_cost"]
    assert nominal_gain_cost != pytest.approx(matched_cost, rel=1e-6)


def test_env_id_selects_the_task(tmp_path):
    result = run_script("evaluate.py", "lqr", "--env", "SegwayRobust-v0", "--episodes", "5", "--out", str(tmp_path),
                        "--no-plots")
    assert result.returncode == 0, result.stderr
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["env_id"] == "SegwayRobust-v0" and data["env_kwargs"]["action_delay"] == 1
    again = run_script("evaluate.py", "lqr", "--env", "SegwayRobust-v0", "--episodes", "5", "--out",
                       str(tmp_path / "b"), "--no-plots")
    assert again.returncode == 0, again.stderr
    assert json.loads((tmp_path / "b" / "results.json").read_text()) == data  # seeded machines and noise
    bad = run_script("evaluate.py", "lqr", "--env", "CartPole-v1")
    assert bad.returncode != 0 and "unknown env id" in bad.stderr and "Traceback" not in bad.stderr


def test_a_tracking_task_gets_its_metrics_and_its_plot(tmp_path):
    result = run_script("evaluate.py", "lqr", "pid", "--env", "SegwayGoto-v0", "--episodes", "6", "--out",
                        str(tmp_path), "--roa-grid", "5")
    assert result.returncode == 0, result.stderr
    assert "arrive (s)" in result.stdout and (tmp_path / "tracking.png").stat().st_size > 0
    data = json.loads((tmp_path / "results.json").read_text())
    lqr, pid = data["policies"]["lqr"], data["policies"]["pid"]
    assert set(evaluation.TRACKING_METRICS) <= set(lqr)
    assert lqr["final_error"] < 0.01 and lqr["reach_time"] < pid["reach_time"]
    assert "final distance (m)" in (tmp_path / "results.md").read_text()
    assert lqr["reached"] == 1.0


def test_a_steady_state_error_wider_than_the_band_never_reaches():
    tracked = np.array([[0.0, 0.5, 0.8, 0.85, 0.85, 0.85]])  # 0.15 short of the command, for good
    r = evaluation.Rollouts(dt=0.1, max_steps=6, x=np.zeros((1, 6)), phi=np.zeros((1, 6)), torque=np.zeros((1, 6)),
                            reward=np.ones((1, 6)), cost=np.zeros((1, 6)), lengths=np.array([6]), x_dot=tracked,
                            command=np.ones((1, 6)), command_kind="velocity")
    m = evaluation.tracking_metrics(r)
    assert m["reached"] == 0.0 and np.isnan(m["reach_time"]) and m["final_error"] == pytest.approx(0.15)


def test_tracking_metrics_on_a_known_response():
    """A command that steps 0 -> 1 at step 2: the response overshoots by 0.2, enters the band at step 5."""
    tracked = np.array([[0.0, 0.0, 0.5, 1.2, 1.08, 1.04, 1.0, 1.0]])
    r = evaluation.Rollouts(dt=0.1, max_steps=8, x=tracked, phi=np.zeros((1, 8)), torque=np.zeros((1, 8)),
                            reward=np.ones((1, 8)), cost=np.zeros((1, 8)), lengths=np.array([8]),
                            x_dot=np.zeros((1, 8)), command=np.array([[0.0, 0.0, 1, 1, 1, 1, 1, 1]]),
                            command_kind="position")
    m = evaluation.tracking_metrics(r)
    assert m["overshoot"] == pytest.approx(0.1)  # the mean of the two commands' overshoots, 0 and 0.2
    assert m["reach_time"] == pytest.approx((0.0 + 0.3) / 2)  # the first from the start; the second 3 steps
    assert m["final_error"] == 0.0 and m["reached"] == 1.0
    assert m["rms_tracking_error"] == pytest.approx(np.sqrt(np.mean((tracked - r.command) ** 2)))


# Files that run code: a model read without unpickling -------------------------------------------------------

class Payload:
    """Unpickling this creates ``marker``: what a crafted file would do instead."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def plant(model, marker):
    """Put a pickle that creates ``marker`` into the zip's JSON ``data`` (its ``_last_obs``, as SB3 writes it)."""
    import base64
    import pickle
    import zipfile

    with zipfile.ZipFile(model) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    data["_last_obs"] = {":type:": "<class 'numpy.ndarray'>",
                         ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(model, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)


@pytest.mark.slow
def test_evaluate_and_export_read_a_model_without_running_its_pickles(ppo_run, tmp_path):
    import pickle
    import shutil

    run = Path(shutil.copytree(ppo_run[0], tmp_path / "run"))  # its config: observations not normalised
    marker, stats_marker = tmp_path / "zip-ran", tmp_path / "pkl-ran"
    plant(run / "model.zip", marker)
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload(stats_marker)))  # beside it, not to be read
    evaluated = run_script("evaluate.py", run / "model.zip", "lqr", "--episodes", "3", "--no-plots")
    assert evaluated.returncode == 0, evaluated.stderr
    exported = run_script("export.py", run / "model.zip", "--out", tmp_path / "policy.npz")
    assert exported.returncode == 0, exported.stderr
    assert not marker.exists() and not stats_marker.exists()
    trusting = run_script("evaluate.py", run / "model.zip", "lqr", "--episodes", "3", "--no-plots", "--trust-pickle")
    assert trusting.returncode == 0 and marker.exists()  # what --trust-pickle means: SB3 unpickles the zip
    assert not stats_marker.exists()  # a run that does not normalise: its stray .pkl is never read
    help_text = run_script("export.py", "--help").stdout
    assert "unpickl" in help_text and "--trust-pickle" in help_text


@pytest.mark.slow
def test_a_model_without_its_run_folder_needs_trust_and_then_is_named_as_unnormalised(ppo_run, tmp_path):
    import shutil

    alone = tmp_path / "copied.zip"
    shutil.copy(ppo_run[0] / "best_model.zip", alone)
    refused = run_script("evaluate.py", alone, "lqr", "--episodes", "2", "--no-plots")
    assert refused.returncode == 2 and "no run folder beside it" in refused.stderr
    assert "--trust-pickle" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    trusted = run_script("evaluate.py", alone, "lqr", "--episodes", "2", "--no-plots", "--trust-pickle", "--algo",
                         "ppo")
    assert trusted.returncode == 0, trusted.stderr
    assert "how its run normalised observations is unknown" in trusted.stderr


@pytest.mark.parametrize("env_id", ALL_ENV_IDS)
def test_video_writes_a_gif_per_policy_on_every_id_at_the_envs_pace(env_id, tmp_path, capsys):
    from PIL import Image

    from segway_gym.cli import evaluate

    out = tmp_path / "out"
    assert evaluate.main(["zero", "--env", env_id, "--episodes", "1", "--no-plots", "--video", "--out", str(out)]) == 0
    assert "video_zero.gif" in capsys.readouterr().out
    with Image.open(out / "video_zero.gif") as gif:
        assert gif.n_frames >= 2 and gif.info["duration"] == 40  # ms: every 4th frame of 10 ms steps
