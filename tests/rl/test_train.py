"""train.py with short budgets: the run folder, evaluate.py reading it, resume, signals, errors."""

import csv
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from conftest import ENV, FAST_EVALUATION, ROOT, run_script

pytestmark = pytest.mark.slow  # training runs, each train.py in a fresh process

FAST = FAST_EVALUATION


@pytest.mark.parametrize("algo", ["sac", "td3", "a2c"])
def test_other_algorithms_train_and_write_the_run_folder(algo, tmp_path):
    out = tmp_path / algo
    extra = ["--set", "learning_starts:200"] if algo in ("sac", "td3") else []
    result = run_script("train.py", "--algo", algo, "--timesteps", "1200", "--out", str(out), *extra, *FAST)
    assert result.returncode == 0, result.stderr
    for name in ("config.yml", "model.zip", "best_model.zip", "evaluations.csv"):
        assert (out / name).is_file(), name


def test_ppo_run_folder_is_complete(ppo_run):
    out, result = ppo_run
    for name in ("config.yml", "model.zip", "best_model.zip", "vecnormalize.pkl", "best_model_vecnormalize.pkl",
                 "evaluations.csv"):
        assert (out / name).is_file(), name
    assert list((out / "monitor").glob("*.csv"))
    assert list((out / "tensorboard").rglob("events.out.tfevents.*"))
    assert list((out / "checkpoints").glob("checkpoint_*_steps.zip"))
    assert "run folder" in result.stdout and "lqr" in result.stdout
    header = (out / "evaluations.csv").read_text().splitlines()[0].split(",")
    assert {"timesteps", "success_rate", "return_ratio_to_lqr", "cost_ratio_to_lqr"} <= set(header)
    assert "evaluate it: python evaluate.py " in result.stdout  # train.py's neighbour in a checkout


def test_the_console_command_names_its_own_evaluate_in_its_closing_hint(tmp_path):
    result = subprocess.run([sys.executable, "-m", "segway_gym", "train", "--algo", "ppo", "--timesteps", "512",
                             "--n-envs", "2", "--set", "n_steps:128", "batch_size:128", "--out", str(tmp_path / "run"),
                             *FAST], capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=240)
    assert result.returncode == 0, result.stderr
    assert "evaluate it: segway-gym evaluate " in result.stdout and "evaluate.py" not in result.stdout


def test_env_wrapper_shapes_training_only(ppo_run):
    out, _ = ppo_run
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["env_kwargs"] == {}  # evaluation: Segway-v0 itself
    shorter = {"segway_gym.envs.wrappers.ShorterEpisodes": {"max_episode_steps": 250}}
    assert shorter in config["hyperparams"]["env_wrapper"]
    monitor = next((out / "monitor").glob("*.csv")).read_text().splitlines()
    lengths = [int(float(line.split(",")[1])) for line in monitor[2:]]
    assert lengths and max(lengths) <= 250


def test_a_finished_run_is_not_overwritten(ppo_run):
    out, _ = ppo_run
    before = (out / "evaluations.csv").read_text()
    result = run_script("train.py", "--algo", "ppo", "--out", str(out), "--timesteps", "100")
    assert result.returncode != 0 and "already holds a run" in result.stderr and "--resume" in result.stderr
    assert (out / "evaluations.csv").read_text() == before


def test_saved_config_reproduces_the_settings(ppo_run):
    out, _ = ppo_run
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["algo"] == "ppo" and config["env_id"] == "Segway-v0" and config["seed"] == 0
    assert __import__("re").fullmatch(r"[0-9a-f]{40}(-dirty)?|unknown", config["commit"])  # the code it ran
    hp = config["hyperparams"]
    assert hp["n_timesteps"] == 2048 and hp["n_envs"] == 4 and hp["n_steps"] == 256
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip", device="cpu")
    assert model.n_steps == 256 and model.n_envs == 4 and model.gamma == hp["gamma"]
    assert model.num_timesteps >= 2048


def test_evaluate_reads_the_model_back(ppo_run, tmp_path):
    out, _ = ppo_run
    result = run_script("evaluate.py", str(out / "best_model.zip"), "--episodes", "3", "--out", str(tmp_path / "e"),
                 "--no-plots")
    assert result.returncode == 0, result.stderr
    import json

    data = json.loads((tmp_path / "e" / "results.json").read_text())
    assert "return_ratio_to_lqr" in data["policies"]["best_model"]


def test_resume_continues_the_step_count(ppo_run):
    out, _ = ppo_run
    result = run_script("train.py", "--resume", str(out), "--timesteps", "3072", "--no-progress")
    assert result.returncode == 0, result.stderr
    from stable_baselines3 import PPO

    assert PPO.load(out / "model.zip", device="cpu").num_timesteps >= 3072
    steps = sorted(int(p.stem.split("_")[1]) for p in (out / "checkpoints").glob("*_steps.zip"))
    assert steps[-1] >= 3072


def test_sigint_leaves_a_loadable_checkpoint(tmp_path):
    out = tmp_path / "interrupted"
    process = subprocess.Popen([sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--timesteps", "10000000",
                                "--out", str(out), "--n-envs", "4", "--set", "n_steps:64", "batch_size:256",
                                "--no-progress", "--eval-freq", "1000000"],
                               cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300

    def episodes() -> int:  # the monitor flushes a row per finished episode, so a row means steps were taken
        return sum(max(0, len(f.read_text().splitlines()) - 2) for f in (out / "monitor").rglob("*monitor.csv"))

    while not episodes() and time.time() < deadline and process.poll() is None:
        time.sleep(0.5)
    assert episodes(), "no episode finished before the signal was due"
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr
    assert "stopped by signal" in stdout
    assert not list((out / "checkpoints").glob(".*.tmp"))
    from stable_baselines3 import PPO

    from segway_gym.rl import runs

    # The newest: the run also keeps the checkpoint it wrote at step 0 (a glob's first file was that one, at
    # times, which made this test fail now and then on CI).
    (steps, newest), *_ = runs.checkpoints(out)
    model = PPO.load(newest, device="cpu")
    assert steps > 0 and model.num_timesteps == steps


@pytest.mark.parametrize(
    "args, message",
    [(["--algo", "dqn"], "invalid choice"),
     (["--algo", "ppo", "--env", "NoSuchEnv-v9"], "unknown env id"),
     (["--algo", "ppo", "--hyperparams", "{bad}"], "no such hyperparameter file"),
     (["--algo", "ppo", "--set", "not_a_hyperparameter:1"], "does not take"),
     (["--algo", "ppo", "--out", "/proc/segway_run"], "not a folder that can be written"),
     (["--resume", "/nonexistent_run"], "no such folder"),
     (["--algo", "ppo", "--set", "policy:NoSuchPolicy"], "PPO on a Segway env takes one of"),
     (["--algo", "ppo", "--set", "policy:MirrorSACPolicy"], "serves sac, not ppo"),
     (["--algo", "ppo", "--set", "normalize:true"], "needs raw observations"),
     (["--algo", "sac", "--set", "policy:MirrorSACPolicy", "policy_kwargs:{activation_fn: relu}"], "must be odd"),
     (["--algo", "ppo", "--set", "train_env_kwargs:[1]"], "train_env_kwargs must be a mapping"),
     (["--algo", "ppo", "--set", "eval_roa:3"], "eval_roa must be true or false"),
     (["--algo", "ppo", "--set", "eval_conditions:[tilt bias 9 rad]"], "unknown condition 'tilt bias 9 rad'"),
     (["--algo", "ppo", "--set", "eval_conditions:tilt_bias_0_2_rad"], "must be a non-empty list"),
     (["--algo", "ppo", "--set", "eval_condition_episodes:0"], "eval_condition_episodes must be"),
     (["--algo", "ppo", "--set", "curriculum:{obs_noise: [0, 0.03, 0.2, 0.2]}"],
      "curriculum: obs_noise must keep noise on the same components (none)"),
     (["--algo", "ppo", "--env", "SegwayRobust-v0", "--set", "curriculum:{speed: 1}"], "curriculum: unknown key"),
     (["--algo", "ppo", "--set", "train_env_kwargs:{tilt_weight: -1}"], "tilt_weight must be a finite number in [0,"),
     (["--algo", "ppo", "--env-kwargs", "no_such_argument:1"], "unexpected keyword argument")],
)
def test_bad_arguments_get_clear_errors(args, message, tmp_path):
    args = [a.replace("{bad}", str(tmp_path / "missing.yml")) for a in args]
    result = run_script("train.py", *args, "--timesteps", "100")
    assert result.returncode != 0
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_bad_yaml_is_a_clear_error(tmp_path):
    broken = tmp_path / "broken.yml"
    broken.write_text("Segway-v0: [unclosed\n")
    result = run_script("train.py", "--algo", "ppo", "--hyperparams", str(broken))
    assert result.returncode != 0 and "not valid YAML" in result.stderr and "Traceback" not in result.stderr
    other = tmp_path / "other.yml"
    other.write_text("CartPole-v1: {n_timesteps: 10}\n")
    result = run_script("train.py", "--algo", "ppo", "--hyperparams", str(other))
    assert result.returncode != 0 and "no hyperparameters for 'Segway-v0'" in result.stderr


def test_linear_schedule_and_policy_kwargs_are_built():
    from segway_gym.rl.hyperparams import algorithm_kwargs

    kwargs = algorithm_kwargs({"learning_rate": "lin_1e-3", "n_timesteps": 5, "normalize": True,
                               "policy_kwargs": {"activation_fn": "tanh", "net_arch": [8]}}, "ppo")
    assert kwargs["learning_rate"](1.0) == pytest.approx(1e-3) and kwargs["learning_rate"](0.5) == pytest.approx(5e-4)
    import torch

    assert kwargs["policy_kwargs"]["activation_fn"] is torch.nn.Tanh
    assert "n_timesteps" not in kwargs and "normalize" not in kwargs


@pytest.mark.parametrize("algo, policy", [("ppo", "MirrorMlpPolicy"), ("a2c", "MirrorMlpPolicy"),
                                          ("sac", "MirrorSACPolicy"), ("td3", "MirrorTD3Policy")])
def test_mirror_policies_are_odd_and_stay_odd_through_training(algo, policy):
    import numpy as np
    import torch

    from segway_gym.rl.algorithms import algorithm_class
    from segway_gym.rl.sb3 import SegwaySB3VecEnv
    from segway_gym.rl.symmetric import POLICIES

    kwargs = {"learning_starts": 50, "batch_size": 32} if algo in ("sac", "td3") else {"n_steps": 64}
    model = algorithm_class(algo)(POLICIES[policy][0], SegwaySB3VecEnv(num_envs=1, seed=0), seed=0, device="cpu",
                                  policy_kwargs={"net_arch": [16, 16], "activation_fn": torch.nn.Tanh}, **kwargs)
    model.learn(200)  # the optimizer must not bring a bias back
    states = np.random.default_rng(0).normal(scale=0.2, size=(64, 4)).astype(np.float32)
    actions, _ = model.predict(states, deterministic=True)
    mirrored, _ = model.predict(-states, deterministic=True)
    np.testing.assert_allclose(mirrored, -actions, atol=1e-6)
    upright, _ = model.predict(np.zeros((1, 4), np.float32), deterministic=True)
    assert np.all(upright == 0.0)
    assert np.abs(actions).max() > 0  # odd, not zero


def test_mirror_policy_refuses_an_activation_that_is_not_odd():
    import torch

    from segway_gym.rl.algorithms import algorithm_class
    from segway_gym.rl.sb3 import SegwaySB3VecEnv
    from segway_gym.rl.symmetric import MirrorActorCriticPolicy

    with pytest.raises(ValueError, match="activation_fn must be odd"):
        algorithm_class("ppo")(MirrorActorCriticPolicy, SegwaySB3VecEnv(num_envs=1), device="cpu",
                               policy_kwargs={"activation_fn": torch.nn.ReLU})


def test_scaled_observation_keeps_the_zero_and_refuses_bad_scales():
    import numpy as np
    import torch
    from gymnasium import spaces

    from segway_gym.rl.symmetric import ScaledObservation

    space = spaces.Box(-np.inf, np.inf, (4,), np.float32)
    extractor = ScaledObservation(space, scale=[0.1, 0.05, 0.2, 0.3])
    obs = torch.tensor([[0.1, -0.05, 0.4, 0.0]])
    torch.testing.assert_close(extractor(obs), torch.tensor([[1.0, -1.0, 2.0, 0.0]]))
    torch.testing.assert_close(extractor(-obs), -extractor(obs))
    for bad in ([1.0, 1.0, 1.0], [1.0, 0.0, 1.0, 1.0]):
        with pytest.raises(ValueError, match="scale must be 4 positive numbers"):
            ScaledObservation(space, scale=bad)


def test_features_extractor_is_named_in_the_hyperparameters():
    from segway_gym.errors import ConfigError
    from segway_gym.rl.hyperparams import algorithm_kwargs
    from segway_gym.rl.symmetric import ScaledObservation

    kwargs = algorithm_kwargs({"policy_kwargs": {"features_extractor_class": "ScaledObservation",
                                                 "features_extractor_kwargs": {"scale": [1, 1, 1, 1]}}}, "sac")
    assert kwargs["policy_kwargs"]["features_extractor_class"] is ScaledObservation
    with pytest.raises(ConfigError, match="features_extractor_class 'Nope'"):
        algorithm_kwargs({"policy_kwargs": {"features_extractor_class": "Nope"}}, "sac")


def test_eval_roa_records_the_map_and_picks_the_best_model_on_it(tmp_path):
    out = tmp_path / "roa"
    result = run_script("train.py", "--algo", "ppo", "--timesteps", "2048", "--n-envs", "4", "--out", str(out),
                 "--set", "n_steps:256", "batch_size:256", "eval_roa:true", *FAST)
    assert result.returncode == 0, result.stderr
    with open(out / "evaluations.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) >= 2
    for row in rows:
        covered = float(row["roa_fraction"])
        assert 0.0 <= covered <= 1.0
        # The ratio is to LQR's share of the same sub-grid, every other point of the map: 80.5% of it (81.7%
        # of the whole map, docs/results.md).
        assert covered / float(row["roa_ratio_to_lqr"]) == pytest.approx(355 / 441)
        assert 0.0 <= float(row["roa_fraction_of_limit"]) <= 1.0  # the packaged limit holds for Segway-v0's map
    best = yaml.safe_load((out / "best.yml").read_text())
    chosen = max(rows, key=lambda r: (float(r["success_rate"]), float(r["roa_fraction"]), float(r["mean_return"])))
    assert best["timesteps"] == int(float(chosen["timesteps"]))
    assert best["roa_fraction"] == pytest.approx(float(chosen["roa_fraction"]))


def test_the_score_ranks_the_map_above_the_return_only_where_it_was_measured():
    from segway_gym.rl.scoring import score

    wide = {"success_rate": 1.0, "roa_fraction": 0.85, "mean_return": 990.0}
    narrow = {"success_rate": 1.0, "roa_fraction": 0.80, "mean_return": 999.0}
    fallen = {"success_rate": 0.95, "roa_fraction": 0.90, "mean_return": 999.0}
    assert score(wide) > score(narrow) > score(fallen)
    assert score({"success_rate": 1.0, "mean_return": 999.0}) > score({"success_rate": 1.0, "mean_return": 990.0})
    steadier = {"success_rate": 1.0, "conditions_ahead": 0.5, "conditions_success": 0.7, "mean_return": 990.0}
    assert score(steadier) > score({**steadier, "conditions_success": 0.6, "mean_return": 999.0})
    assert score({**steadier, "conditions_ahead": 1.0, "conditions_success": 0.5}) > score(steadier)
    assert score({**steadier, "roa_fraction": 0.8}) > score({**steadier, "roa_fraction": 0.7,
                                                             "conditions_success": 0.9})


def test_eval_conditions_record_each_conditions_success_and_pick_the_best_model_on_them(tmp_path):
    out = tmp_path / "conditions"
    result = run_script("train.py", "--algo", "ppo", "--env", "SegwayRobust-v0", "--timesteps", "2048", "--n-envs", "4",
                 "--out", str(out), "--set", "n_steps:256", "batch_size:256",
                 "eval_conditions:[tilt bias 0.2 rad, imu_noise_50_robust]", "eval_condition_episodes:6", *FAST)
    assert result.returncode == 0, result.stderr
    with open(out / "evaluations.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) >= 2
    keys = ("success_tilt_bias_0_2_rad", "success_imu_noise_50_robust")
    for row in rows:
        success = [float(row[key]) for key in keys]
        assert all(s in {k / 6 for k in range(7)} for s in success)  # six episodes each
        assert float(row["conditions_success"]) == pytest.approx(np.mean(success))
        assert 0.0 <= float(row["conditions_ahead"]) <= 1.0
    best = yaml.safe_load((out / "best.yml").read_text())
    keys = ("success_rate", "conditions_ahead", "conditions_success", "mean_return")
    chosen = max(rows, key=lambda r: tuple(float(r[k]) for k in keys))
    assert best["timesteps"] == int(float(chosen["timesteps"]))
    assert best["score"] == [pytest.approx(float(chosen[k])) for k in keys]


def test_the_condition_check_plays_each_condition_as_the_suite_does():
    # Same starts, machines, biases and noise as the suite's cell with that seed: LQR's success matches.
    from segway_gym.control.planar import baselines, suite
    from segway_gym.envs.registration import ROBUST_DEFAULTS

    check = suite.ConditionCheck(dict(ROBUST_DEFAULTS), ["IMU noise 50 × robust", "tilt_bias_0_2_rad"], 12, 7)
    assert check.kwargs["tilt_bias_0_2_rad"]["observe_actions"] == 1  # as many past actions as the task shows
    assert "obs_noise" not in check.kwargs["tilt_bias_0_2_rad"]  # the condition alone, not the robust default
    cells = suite.run_suite({"lqr": "lqr", "lqr_delay": "lqr_delay"}, 12, 7, {"observe_actions": 1},
                            suite.conditions_named(["imu_noise_50_robust", "tilt_bias_0_2_rad"]))["results"]
    by_key = dict(zip(check.kwargs, cells.values(), strict=True))
    for key, cell in by_key.items():
        assert check.classical[key] == {name: cell[name]["success_rate"] for name in ("lqr", "lqr_delay")}
    measured = check.measure(baselines.baseline("lqr", {"observe_actions": 1}))
    assert measured["success_imu_noise_50_robust"] == by_key["imu_noise_50_robust"]["lqr"]["success_rate"]
    # LQR is never ahead of itself where it falls, and is where nothing falls.
    assert measured["conditions_ahead"] == np.mean([min(c.values()) == 1.0 for c in check.classical.values()])


def test_the_region_of_attraction_config_is_the_packaged_segway_config_trained_wide():
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR, SCRIPT_SECTION

    packaged = yaml.safe_load((HYPERPARAMS_DIR / "serial" / "ppo.yml").read_text())  # what roa started from
    roa = yaml.safe_load((HYPERPARAMS_DIR / "roa" / "ppo.yml").read_text())
    differ = {key for key in packaged["Segway-v0"].keys() | roa["Segway-v0"].keys()
              if packaged["Segway-v0"].get(key) != roa["Segway-v0"].get(key)}
    assert differ == {"n_timesteps", "env_wrapper", "n_epochs"}
    assert roa["Segway-v0"]["n_epochs"] == packaged["Segway-v0"]["n_epochs"] // 2
    shaped, shorter = roa["Segway-v0"]["env_wrapper"]
    packaged_shaped, packaged_shorter = packaged["Segway-v0"]["env_wrapper"]
    assert shorter == packaged_shorter
    name = "segway_gym.envs.wrappers.ShapedReward"
    assert shaped[name] == {**packaged_shaped[name], "alive_bonus": 2.0, "max_cost": 2.0}
    assert roa[SCRIPT_SECTION]["Segway-v0"] == {"train_env_kwargs": {"reset_noise": [0.1, 0.5, 0.1, 2.5]},
                                                "eval_roa": True, "eval_freq": 2500}


def test_the_history_config_is_the_robust_bias_config_with_a_history_of_eight_readings():
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR, SCRIPT_SECTION

    robust = yaml.safe_load((HYPERPARAMS_DIR / "robust" / "ppo.yml").read_text())
    history = yaml.safe_load((HYPERPARAMS_DIR / "history" / "ppo.yml").read_text())
    entry, base = history["SegwayRobust-v0"], robust["SegwayRobust-v0"]
    differ = {key for key in entry.keys() | base.keys() if entry.get(key) != base.get(key)}
    assert differ == {"n_timesteps", "frame_stack"} and entry["frame_stack"] == 8
    own, base_own = history[SCRIPT_SECTION]["SegwayRobust-v0"], robust[SCRIPT_SECTION]["SegwayRobust-v0"]
    assert own["train_env_kwargs"]["reset_noise"] == base_own["train_env_kwargs"]["reset_noise"]
    from segway_gym.control.planar.suite import conditions_named
    from segway_gym.envs.registration import ROBUST_DEFAULTS

    heavy = conditions_named(["robust_sensor_30"])[0].env_kwargs_on(ROBUST_DEFAULTS)
    for key in ("obs_noise", "tilt_bias", "position_resolution"):  # the suite's cell, as it is
        assert own["train_env_kwargs"][key] == pytest.approx(heavy[key]), key


def test_the_robust_bias_config_is_the_packaged_robust_config_with_its_changes_named():
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR, SCRIPT_SECTION, load_hyperparams

    packaged = load_hyperparams("ppo", "SegwayRobust-v0", HYPERPARAMS_DIR / "serial" / "ppo.yml")
    robust = yaml.safe_load((HYPERPARAMS_DIR / "robust" / "ppo.yml").read_text())
    entry = robust["SegwayRobust-v0"]
    differ = {key for key in packaged.keys() | entry.keys() if packaged.get(key) != entry.get(key)}
    assert differ == {"n_timesteps", "env_wrapper"}
    (shaped, _), (packaged_shaped, _) = entry["env_wrapper"], packaged["env_wrapper"]
    name = "segway_gym.envs.wrappers.ShapedReward"
    assert shaped[name] == {**packaged_shaped[name], "position_weight": 10.0, "alive_bonus": 2.0}
    assert robust[SCRIPT_SECTION]["SegwayRobust-v0"] == {
        "train_env_kwargs": {"reset_noise": [2.0, 0.1, 0.1, 0.1]},
        "eval_conditions": ["imu_noise_50_robust", "tilt_bias_0_2_rad"]}


@pytest.mark.parametrize("n_envs, extra", [(2, ["eval_roa:true"]), (256, [])],
                         ids=["the map starts the pool", "the training env starts it"])
def test_training_keeps_its_torch_threads_when_numbas_thread_pool_starts(n_envs, extra, tmp_path):
    # numba's OpenMP layer sets OpenMP's thread count to every core in its first parallel pass (the first
    # batch large enough for the numba backend: the map's 441 starts, or 256 training envs), and torch shares
    # it. A fresh process, so that the pool starts inside the run; the thread count is read at every step.
    script = f"""
import torch
from segway_gym.rl import experiment
from segway_gym.rl.config import new_config
config = new_config("ppo", None, [], 0, "batched", "cpu", 1, None,
                               ["n_steps:8", "batch_size:64", *{extra!r}], timesteps=2048, n_envs={n_envs},
                               eval_freq=1024, eval_episodes=2)
seen = set()
make_callback = experiment.make_callback
def watched(*args, **kwargs):
    callback = make_callback(*args, **kwargs)
    on_step = callback._on_step
    callback._on_step = lambda: seen.add(torch.get_num_threads()) or on_step()
    return callback
experiment.make_callback = watched
experiment.run(config, {str(tmp_path / "run")!r}, progress_bar=False, say=lambda line: None)
print(sorted(seen))
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, env=ENV,
                            timeout=240)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[1]"


# What a new user broke: wrappers the batch cannot equal, and names that would import code --------------------

@pytest.mark.parametrize("wrapper", ["gymnasium.wrappers.OrderEnforcing", "gymnasium.wrappers.ClipAction"])
def test_dummy_and_subproc_vec_envs_take_any_wrapper_the_batch_cannot(tmp_path, wrapper):
    data = yaml.safe_load((ROOT / "segway_gym" / "hyperparams" / "ppo.yml").read_text())
    entry = data["Segway-v0"]
    entry["env_wrapper"] = [*entry["env_wrapper"], wrapper]
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({"Segway-v0": entry}))
    tiny = ["--algo", "ppo", "--hyperparams", str(path), "--timesteps", "512", "--n-envs", "2", "--set", "n_steps:128",
            "batch_size:128", *FAST]
    dummy = run_script("train.py", *tiny, "--vec-env", "dummy", "--out", tmp_path / "dummy")
    assert "use --vec-env dummy or subproc" not in dummy.stderr
    if wrapper.endswith("ClipAction"):  # it widens the action space to ±inf, which SB3 itself refuses
        assert dummy.returncode == 2 and "finite lower and upper bound" in dummy.stderr
    else:
        assert dummy.returncode == 0, dummy.stderr
    batched = run_script("train.py", *tiny, "--out", tmp_path / "batched")
    assert batched.returncode == 2 and "use --vec-env dummy or subproc" in batched.stderr
    assert not (tmp_path / "batched").exists()


@pytest.mark.parametrize("setting", ["policy:evil.Policy",
                                     "policy_kwargs:{features_extractor_class: evil.Extractor}",
                                     "env_wrapper:[evil.Wrapper]"])
def test_a_class_outside_the_allowed_packages_is_refused_before_it_is_imported(tmp_path, setting):
    marker = tmp_path / "ran"
    (tmp_path / "evil.py").write_text(f"open({str(marker)!r}, 'w').write('import-time code ran')\n"
                                      "class Policy: pass\nclass Extractor: pass\nclass Wrapper: pass\n")
    env = {**ENV, "PYTHONPATH": str(tmp_path)}
    result = run_script("train.py", "--algo", "ppo", "--timesteps", "512", "--set", setting, "--vec-env", "dummy",
                        "--out", tmp_path / "run", env=env)
    assert result.returncode == 2 and "only classes of segway_gym, stable_baselines3" in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not marker.exists()
