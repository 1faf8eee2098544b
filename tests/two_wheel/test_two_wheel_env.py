"""SegwayTurn-v0 and SegwayPath-v0: the two-wheeled envs, their batch, their paths and their LQR."""

import copy
import json
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from conftest import step_backends_alike
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import segway_gym
from segway_gym import SegwayEnv, TwoWheelEnv, TwoWheelVectorEnv
from segway_gym.control.two_wheel import baselines as two_wheel_baselines
from segway_gym.control.two_wheel import controllers as two_wheel_control
from segway_gym.envs.core.contract import PARAMS_INFO
from segway_gym.envs.registration import TWO_WHEEL_DEFAULTS
from segway_gym.envs.two_wheel import paths
from segway_gym.envs.two_wheel.task import COST_TERMS, TwoWheelTask
from segway_gym.sim import two_wheel
from segway_gym.sim.two_wheel import TwoWheelParams

IDS = segway_gym.TWO_WHEEL_ENV_IDS
PERFECT_IDS = tuple(env_id for env_id in IDS if "param_ranges" not in TWO_WHEEL_DEFAULTS[env_id])


@pytest.mark.parametrize("env_id", IDS)
def test_registration_spaces_and_batch_entry_point(env_id):
    env = gym.make(env_id)
    assert isinstance(env.unwrapped, TwoWheelEnv) and env.spec.max_episode_steps == 1000
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    columns = env.unwrapped.task.observation_columns()
    # Riding: 4 sensors and 2 commands; a path: 4 sensors, 2 errors and 4 points; robust: and the last action.
    shape = {"SegwayTurn-v0": (6,), "SegwayPath-v0": (14,), "SegwayPathRobust-v0": (16,)}[env_id]
    assert env.observation_space.shape == (len(columns),) == shape
    envs = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, TwoWheelVectorEnv)
    assert envs.single_observation_space == env.observation_space


def test_equal_torques_ride_exactly_as_segway_v0():
    """The issue's reduction: equal wheel actions (each of a 100 N·m motor) are Segway-v0's action of its
    200 N·m motor, and x, phi and their rates agree step by step to 1e-9, through a fall."""
    rng = np.random.default_rng(5)
    planar, turning = SegwayEnv(), TwoWheelEnv()
    assert TwoWheelParams().planar() == planar.params
    start = [0.2, 0.15, -0.3, 0.4]
    planar.reset(options={"state": start})
    turning.reset(options={"state": [start[0], 0.0, 0.0, start[1], start[2], 0.0, start[3]]})
    ended = False
    for _ in range(400):
        a = float(rng.uniform(-1, 1))
        _, _, planar_done, _, planar_info = planar.step(np.array([a], dtype=np.float32))
        _, _, turning_done, _, info = turning.step(np.array([a, a], dtype=np.float32))
        x, y, heading, pitch, speed, yaw_rate, pitch_rate = turning.state
        np.testing.assert_allclose([x, pitch, speed, pitch_rate], planar.state, rtol=0, atol=1e-9)
        assert y == heading == yaw_rate == 0.0
        assert info["left_torque"] + info["right_torque"] == pytest.approx(planar_info["torque"], abs=1e-9)
        assert info["energy"] == pytest.approx(planar_info["energy"], rel=1e-12)
        if planar_done:  # Segway-v0 ends at its track limit or a fall; ride on until the body falls
            ended = ended or abs(planar.state[1]) > 0.5
        if turning_done:
            break
    assert turning_done and ended


def test_a_larger_right_torque_turns_left():
    env = TwoWheelEnv()
    env.reset(options={"state": [0.0] * 7})
    for _ in range(20):
        env.step(np.array([0.0, 0.2], dtype=np.float32))
    assert env.state[5] > 0  # counter-clockwise


@pytest.mark.parametrize("env_id", PERFECT_IDS)
def test_env_i_of_the_batch_matches_a_single_env_across_an_autoreset(env_id):
    n, steps = 4, 160
    kwargs = TWO_WHEEL_DEFAULTS[env_id]
    vec = TwoWheelVectorEnv(n, max_episode_steps=70, **kwargs)
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.2, 1.2, (steps, n, 2))
    obs, info = vec.reset(seed=7)
    # A batch of one draws what the single env draws from the same seed.
    single_obs, single_info = TwoWheelEnv(**kwargs).reset(seed=7)
    one_obs, _ = TwoWheelVectorEnv(1, **kwargs).reset(seed=7)
    np.testing.assert_allclose(one_obs[0], single_obs, rtol=0, atol=1e-6)
    singles = [TwoWheelEnv(**kwargs) for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(seed=0)
        _copy_episode(vec, i, env)
    pending = np.zeros(n, dtype=bool)
    resets = 0
    for t in range(steps):
        obs, reward, terminated, truncated, info = vec.step(actions[t])
        for i, env in enumerate(singles):
            if pending[i]:
                assert reward[i] == 0 and not terminated[i] and not truncated[i]
                _copy_episode(vec, i, env)
                resets += 1
                continue
            s_obs, s_reward, s_terminated, _, s_info = env.step(actions[t, i])
            np.testing.assert_allclose(vec.state[i], env.state, rtol=0, atol=1e-12)
            np.testing.assert_allclose(obs[i], s_obs, rtol=1e-6, atol=1e-6)
            assert reward[i] == pytest.approx(s_reward, abs=1e-12)
            assert terminated[i] == s_terminated
            assert set(info) == set(s_info)
            for key, value in s_info.items():
                assert info[key][i] == pytest.approx(value, abs=1e-9), key
        pending = terminated | truncated
    assert resets >= n


def _copy_episode(vec, i, env):
    """Put env i's episode of the batch (its state, commands or path) into the single env."""
    env.reset(options={"state": vec.state[i]})
    if vec.task.goal == "ride":
        env._schedules = tuple((starts[:, i].tolist(), levels[:, i].tolist()) for starts, levels in vec._schedules)
        env._references, env._command_change = env._commands_at(0)
        assert env._references == tuple(float(v) for v in vec._references[:, i])
    else:
        env._path = vec._path[i].copy()
        env._path_rows = env._path.tolist()
        env._index = int(vec._index[i])


@pytest.mark.parametrize("bad", [[0.1], [0.1, 0.2, 0.3], [np.nan, 0.0], [0.0, np.inf], "0.1", [True, False],
                                 None, [[0.1, 0.2]]])
def test_bad_actions_raise_and_change_nothing(bad):
    env = TwoWheelEnv()
    env.reset(seed=0)
    before = env.state
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    np.testing.assert_array_equal(env.state, before)
    vec = TwoWheelVectorEnv(2)
    vec.reset(seed=0)
    before = vec.state
    with pytest.raises(ValueError, match="actions"):
        vec.step(bad if isinstance(bad, str) or bad is None else np.array([bad, bad]))
    np.testing.assert_array_equal(vec.state, before)


def test_actions_are_clipped():
    env = TwoWheelEnv()
    env.reset(seed=0)
    info = env.step(np.array([3.0, -7.0]))[4]
    assert (info["left_torque"], info["right_torque"]) == (100.0, -100.0)


@pytest.mark.parametrize("kwargs, name", [
    ({"goal": "walk"}, "goal"), ({"dt": 0}, "dt"), ({"tilt_limit": 2.0}, "tilt_limit"),
    ({"reset_noise": [0.1] * 4}, "reset_noise"), ({"speed_range": [1, -1]}, "speed_range"),
    ({"yaw_rate_range": "fast"}, "yaw_rate_range"), ({"command_hold": [0, 1]}, "command_hold"),
    ({"speed_weight": -1}, "speed_weight"), ({"max_cost": 0}, "max_cost"), ({"path_speed": 0}, "path_speed"),
    ({"max_curvature": -0.1}, "max_curvature"), ({"lookahead": []}, "lookahead"),
    ({"lookahead": [1, "far"]}, "lookahead"), ({"path_limit": 0}, "path_limit"),
    ({"params": {"track_width": 0}}, "track_width"), ({"params": {"body_length": 1}}, "body_length"),
    ({"goal": "path", "reset_noise": [0, 2, 0, 0, 0, 0, 0]}, "reset_noise"),
])
def test_bad_arguments_raise_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TwoWheelEnv(**kwargs)
    with pytest.raises(ValueError, match=name):
        TwoWheelVectorEnv(2, **kwargs)


def test_unknown_arguments_and_options_are_refused():
    with pytest.raises(TypeError, match="track_limit"):
        TwoWheelEnv(track_limit=3.0)  # a planar argument: the floor has no track
    env = TwoWheelEnv()
    with pytest.raises(ValueError, match="seed_state"):
        env.reset(options={"seed_state": 1})
    for state in ([0.0] * 4, [0, 0, 0, 0.9, 0, 0, 0], [0, 0, 0, 0, math.nan, 0, 0], ["a"] * 7):
        with pytest.raises(ValueError, match="options"):
            env.reset(options={"state": state})


@pytest.mark.parametrize("env_id", IDS)
def test_observations_stay_in_the_space_and_info_has_the_same_keys(env_id):
    env = gym.make(env_id)
    space = env.observation_space
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    keys = set(info) - {PARAMS_INFO}  # a reset's own: the episode's machine, where it is drawn
    assert set(COST_TERMS) <= keys and {"cost", "left_torque", "right_torque", "energy"} <= keys
    assert ("params" in info) == ("param_ranges" in TWO_WHEEL_DEFAULTS[env_id])
    episodes = 0
    for _ in range(3000):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        assert obs in space and set(info) == keys
        assert 0.0 <= reward <= 1.0
        assert info["cost"] == pytest.approx(sum(info[k] for k in COST_TERMS))
        if terminated or truncated:
            episodes += 1
            obs, info = env.reset()
    assert episodes >= 3


def test_the_riding_commands_change_and_the_observation_shows_the_next():
    env = gym.make("SegwayTurn-v0")
    rider = two_wheel_baselines.two_wheel_baseline("lqr", {"goal": "ride"})  # rides the whole episode, up
    obs, info = env.reset(seed=0)
    assert (obs[4], obs[5]) == pytest.approx((info["speed_command"], info["yaw_rate_command"]))
    seen, shown = set(), (obs[4], obs[5])
    for _ in range(1000):
        obs, _, terminated, truncated, info = env.step(rider(obs))
        assert not terminated
        assert (info["speed_command"], info["yaw_rate_command"]) == pytest.approx(shown)  # scored as shown
        shown = (obs[4], obs[5])
        seen.add(shown)
        assert -1.5 <= obs[4] <= 1.5 and -1.0 <= obs[5] <= 1.0
    assert truncated and len(seen) >= 4  # both commands change every 2-4 s, apart


# Paths ----------------------------------------------------------------------------------------

def test_paths_are_smooth_start_at_the_origin_and_keep_their_spacing():
    model = paths.PathModel()
    path = model.from_uniforms(np.random.default_rng(0).random((50, model.draws)), duration=10.0)
    assert path.shape == (50, model.points(10.0), 3)
    np.testing.assert_array_equal(path[:, 0], 0.0)
    steps = np.hypot(*np.diff(path[:, :, :2], axis=1).transpose(2, 0, 1))
    np.testing.assert_allclose(steps, model.path_spacing, rtol=1e-12)
    curvature = np.diff(path[:, :, 2], axis=1) / model.path_spacing
    assert np.abs(curvature).max() <= model.max_curvature + 1e-12
    assert np.abs(curvature).max() > 0.5 * model.max_curvature  # bends, not a straight line
    # Each point's heading is the direction to the next, to the spacing's order.
    chord = np.arctan2(*np.diff(path[:, :, 1::-1], axis=1).transpose(2, 0, 1))
    assert np.abs(paths.wrap_angle(chord - 0.5 * (path[:, 1:, 2] + path[:, :-1, 2]))).max() < 1e-12


def test_path_errors_in_the_machines_frame():
    model = paths.PathModel(lookahead=(1.0,))
    path = model.from_uniforms(np.random.default_rng(1).random((1, model.draws)), duration=10.0)
    k = 40
    px, py, heading = path[0, k]
    normal = np.array([-math.sin(heading), math.cos(heading)])
    # 0.3 m to the path's left, turned 0.2 rad to the right of it.
    x, y = np.array([px, py]) + 0.3 * normal
    index = paths.nearest(path, np.array([k - 3]), x, y, model.window(0.01))
    assert index.tolist() == [k]
    cross, heading_error, progress, ahead = paths.errors(path, index, x, y, heading - 0.2, model)
    assert cross[0] == pytest.approx(0.3) and heading_error[0] == pytest.approx(-0.2)
    assert progress[0] == pytest.approx(k * model.path_spacing)
    target = path[0, k + 10, :2] - [x, y]  # 1 m further along the path
    forward = target @ [math.cos(heading - 0.2), math.sin(heading - 0.2)]
    left = target @ [-math.sin(heading - 0.2), math.cos(heading - 0.2)]
    np.testing.assert_allclose(ahead[0], [forward, left], rtol=1e-12)


def test_leaving_the_path_ends_the_episode():
    env = TwoWheelEnv(goal="path", path_limit=0.5)
    rider = two_wheel_baselines.two_wheel_baseline("lqr", {"goal": "ride"})
    obs, _ = env.reset(seed=0)
    terminated, steps = False, 0
    while not terminated and steps < 1000:  # balanced, in a tight circle to the left: away from the path
        obs, _, terminated, _, info = env.step(rider(np.r_[obs[:4], 0.5, 1.0]))
        steps += 1
    assert terminated and abs(env.state[3]) < 0.5 and info["cost_cross_track"] > 0.5 ** 2


# The LQR baseline -------------------------------------------------------------------------------

def test_the_linearisation_matches_finite_differences_of_the_model():
    params = TwoWheelParams(track_width=0.6, body_yaw_inertia=4.0)
    a, b = two_wheel_control.linearization(params)
    machine = two_wheel.model(params)
    places = [3, 4, 5, 6]  # pitch, speed, yaw_rate, pitch_rate in the 7-state

    def derivative(s, u):
        state = [0.0] * 7
        for place, value in zip(places, s, strict=True):
            state[place] = value
        d = two_wheel.state_derivative(state, u[0] * params.max_torque, u[1] * params.max_torque, machine)
        return np.array([d[p] for p in places])

    h = 1e-6
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        np.testing.assert_allclose((derivative(e, (0, 0)) - derivative(-e, (0, 0))) / (2 * h), a[:, j], atol=1e-6)
    for j in range(2):
        u = np.zeros(2)
        u[j] = h
        np.testing.assert_allclose((derivative(np.zeros(4), u) - derivative(np.zeros(4), -u)) / (2 * h), b[:, j],
                                   rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("env_id", IDS)
def test_lqr_rides_and_follows_every_episode(env_id):
    kwargs = TWO_WHEEL_DEFAULTS[env_id]
    path = kwargs.get("goal") == "path"
    policy = two_wheel_baselines.two_wheel_baseline("lqr", kwargs)
    envs = TwoWheelVectorEnv(20, **kwargs)
    obs, _ = envs.reset(seed=11)
    fell = np.zeros(20, dtype=bool)
    errors = []
    for _ in range(1000):
        obs, _, terminated, _, info = envs.step(policy(obs))
        fell |= terminated
        errors.append(obs[:, 4] if path else obs[:, 3] - info["yaw_rate_command"])
    assert not fell.any()
    errors = np.array(errors)[100:]
    if path:
        assert np.sqrt(np.mean(errors ** 2)) < 0.1  # m off the path
        assert info["progress"].min() > 7.5  # m in 10 s at 1 m/s (pushes, on the robust machines, slow it)
    else:
        assert np.median(np.abs(errors)) < 0.05  # rad/s off the commanded yaw rate
    zero = two_wheel_baselines.two_wheel_baseline("zero", kwargs)
    assert zero(obs).shape == (20, 2) and not zero(obs).any()
    with pytest.raises(ValueError, match="lqr_delay"):
        two_wheel_baselines.two_wheel_baseline("lqr_delay", kwargs)


def test_render_draws_the_floor_and_the_pitch():
    env = gym.make("SegwayPath-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([0.2, 0.25], dtype=np.float32))
    frame = env.render()
    assert frame.shape == (400, 800, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # more than a blank frame
    grid = TwoWheelVectorEnv(4, render_mode="rgb_array", goal="ride")
    grid.reset(seed=0)
    grid.step(np.zeros((4, 2)))
    assert grid.render().shape == (2 * 200, 2 * 400, 3)
    assert TwoWheelTask().env_kwargs()["goal"] == "ride"
    assert TwoWheelEnv(**TwoWheelTask(goal="path").env_kwargs()).task == TwoWheelTask(goal="path")


@pytest.mark.slow  # a command, end to end
def test_evaluate_scores_the_baselines_on_the_floor(tmp_path, capsys):
    from segway_gym.cli import evaluate

    out = tmp_path / "eval"
    assert evaluate.main(["lqr", "zero", "--env", "SegwayPath-v0", "--episodes", "4", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["policies"]["lqr"]["success_rate"] == 1.0 and results["policies"]["zero"]["success_rate"] == 0.0
    lqr = results["policies"]["lqr"]
    assert lqr["mean_progress"] > 8.0 and 0 < lqr["rms_cross_track"] < lqr["max_cross_track"] < 0.5
    assert 0 < lqr["rms_heading_error"] < 0.2 and math.isnan(lqr["rms_yaw_rate_error"])
    assert {"results.md", "floor.png"} <= {p.name for p in out.iterdir()}
    capsys.readouterr()
    assert evaluate.main(["runs/x/best_model.zip", "--env", "SegwayTurn-v0", "--episodes", "2"]) == 2
    assert capsys.readouterr().err == "evaluate.py: error: runs/x/best_model.zip: no such model file\n"
    assert evaluate.main(["pretrained:ppo", "pid", "--env", "SegwayTurn-v0", "--episodes", "2"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "baselines lqr, mpc, zero and the policies trained on it" in error
    assert "got 'pid'" in error
    assert evaluate.main(["pretrained:Segway-v0/ppo", "--env", "SegwayTurn-v0", "--episodes", "2"]) == 2
    assert "pretrained:Segway-v0/ppo was trained on Segway-v0, not SegwayTurn-v0" in capsys.readouterr().err
    # The robustness suite serves the riding task too (tests/two_wheel/test_two_wheel_suite.py has the path's).
    assert evaluate.main(["lqr", "--env", "SegwayTurn-v0", "--suite", "robust", "--episodes", "1"]) == 0
    assert "| tyre mismatch 16 mm | 100% |" in capsys.readouterr().out


# Training on the floor ----------------------------------------------------------------------------

def test_a_two_wheeled_run_config_is_checked_before_anything_trains():
    from pathlib import Path

    import yaml

    from segway_gym.errors import ConfigError
    from segway_gym.rl.config import new_config, task_kwargs

    config = new_config("ppo", "SegwayPath-v0", ["path_speed:1.5"], 0, "batched", "cpu", 1, None, [])
    assert task_kwargs(config)["goal"] == "path" and task_kwargs(config)["path_speed"] == 1.5
    # The packaged rewards of the path (its YAML's train_env_kwargs) go into the run's config as they are.
    packaged = yaml.safe_load((Path(segway_gym.__file__).parent / "hyperparams" / "ppo.yml").read_text())
    rewards = packaged["train.py"]["SegwayPath-v0"]["train_env_kwargs"]
    assert config["hyperparams"]["train_env_kwargs"] == rewards
    assert set(rewards) == {"alive_bonus", "max_cost", "cross_track_weight", "heading_weight"}
    with pytest.raises(ConfigError, match="path_speed"):
        new_config("ppo", "SegwayPath-v0", ["path_speed:-1"], 0, "batched", "cpu", 1, None, [])
    with pytest.raises(ConfigError, match="eval_roa"):
        new_config("ppo", "SegwayTurn-v0", [], 0, "batched", "cpu", 1, None, ["eval_roa:true"])
    with pytest.raises(ConfigError, match="without wrappers"):
        new_config("ppo", "SegwayTurn-v0", [], 0, "batched", "cpu", 1, None,
                   ["env_wrapper:[{segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 100}}]"])


@pytest.mark.slow
def test_train_resume_and_evaluate_a_ppo_on_the_path(tmp_path):
    from tests.conftest import run_script

    run = tmp_path / "run"
    first = run_script("train.py", "--algo", "ppo", "--env", "SegwayPath-v0", "--timesteps", 2048, "--n-envs", 4,
                       "--eval-freq", 1024, "--eval-episodes", 4, "--out", run)
    assert first.returncode == 0, first.stderr
    assert "--env SegwayPath-v0" in first.stdout  # the hint to evaluate it names its env
    resumed = run_script("train.py", "--resume", run, "--timesteps", 4096)
    assert resumed.returncode == 0, resumed.stderr
    rows = (run / "evaluations.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,") and len(rows) == 1 + 4 and "cost_ratio_to_lqr" in rows[0]
    table = run_script("evaluate.py", run / "best_model.zip", "lqr", "--episodes", 4, "--out", tmp_path / "eval")
    assert table.returncode == 0, table.stderr
    results = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert results["env_id"] == "SegwayPath-v0" and set(results["policies"]) == {"best_model", "lqr"}
    wrong = run_script("evaluate.py", run / "best_model.zip", "lqr", "--env", "SegwayTurn-v0", "--episodes", 2)
    assert wrong.returncode == 2 and "trained on SegwayPath-v0" in wrong.stderr


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_two_action_exports_equal_predict_in_every_format(algo, tmp_path):
    """export.py's formats hold a policy of two actions: each equals SB3's predict to 1e-5, on random
    observations and along episodes the exported policy drives."""
    import torch
    from stable_baselines3 import PPO, SAC

    from segway_gym.export import load_policy, write
    from segway_gym.rl.export import from_sb3
    from segway_gym.rl.sb3 import SegwaySB3VecEnv
    from tests.rl.test_export import compile_c

    torch.set_num_threads(1)
    venv = SegwaySB3VecEnv(num_envs=4, seed=0, env_id="SegwayPath-v0", **TWO_WHEEL_DEFAULTS["SegwayPath-v0"])
    model = (PPO("MlpPolicy", venv, n_steps=64, seed=0) if algo == "ppo"
             else SAC("MlpPolicy", venv, learning_starts=50, seed=0))
    model.learn(400)
    policy = from_sb3(model, None, algo=algo, env_id="SegwayPath-v0", env_kwargs={})
    assert (policy.observation_size, policy.action_size) == (14, 2)
    formats = {"numpy": policy}
    for suffix in (".npz", ".onnx", ".c"):
        path = tmp_path / f"policy{suffix}"
        write(policy, path)
        formats[suffix] = compile_c(path, actions=2) if suffix == ".c" else load_policy(path)
    obs = np.random.default_rng(0).normal(size=(2000, 14)).astype(np.float32) * 0.5
    expected = model.predict(obs, deterministic=True)[0]
    assert np.ptp(expected[:, 0] - expected[:, 1]) > 1e-3  # two different actions: the comparison means something
    for name, exported in formats.items():
        np.testing.assert_allclose(exported(obs), expected, rtol=0, atol=1e-5, err_msg=name)
    state = venv.reset()
    for _ in range(200):
        actions = formats[".c"](state)
        np.testing.assert_allclose(actions, model.predict(state, deterministic=True)[0], rtol=0, atol=1e-5)
        state, *_ = venv.step(actions)


# The sensors' and motors' disturbances ------------------------------------------------------------

NOISY = {"obs_noise": [0.003, 0.02, 0.02, 0.02], "tilt_bias": 0.05, "torque_noise": 4.0, "action_delay": 2,
         "observe_actions": 1}


@pytest.mark.parametrize("env_id", IDS)
def test_a_noisy_batch_of_one_draws_what_the_single_env_draws(env_id):
    kwargs = {**TWO_WHEEL_DEFAULTS[env_id], **NOISY}
    env, vec = TwoWheelEnv(**kwargs), TwoWheelVectorEnv(1, **kwargs)
    obs, _ = env.reset(seed=3)
    batch_obs, _ = vec.reset(seed=3)
    np.testing.assert_array_equal(batch_obs[0], obs)
    policy = two_wheel_baselines.two_wheel_baseline("lqr", kwargs)
    for _ in range(200):
        action = policy(obs)
        obs, reward, terminated, _, info = env.step(action)
        batch_obs, batch_reward, *_ = vec.step(action[None])
        np.testing.assert_allclose(vec.state[0], env.state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch_obs[0], obs, rtol=0, atol=1e-6)
        assert batch_reward[0] == pytest.approx(reward, abs=1e-12)
        assert not terminated  # LQR rides through this much noise


def test_the_sensors_read_with_noise_and_bias_and_the_motors_act_late_and_noisily():
    env = TwoWheelEnv(**NOISY)
    obs, _ = env.reset(seed=0, options={"state": [0.0] * 7})
    bias = env._tilt_bias
    assert 0 < abs(bias) <= 0.05
    readings = []
    actions = [np.array([0.3, 0.1], dtype=np.float32), np.array([-0.2, 0.4], dtype=np.float32), np.zeros(2)]
    torques = []
    for action in actions + [np.zeros(2)] * 50:
        obs, _, _, _, info = env.step(action)
        readings.append(obs[0] - env.state[3])  # the pitch reading's error
        torques.append((info["left_torque"], info["right_torque"]))
    # Two steps late: the first two steps command nothing, the third the first action (with its noise).
    assert max(map(abs, torques[0] + torques[1])) < 4.0 * 5
    assert torques[2][0] == pytest.approx(30.0, abs=4.0 * 5) and torques[2][1] == pytest.approx(10.0, abs=4.0 * 5)
    assert np.std([t[0] - 0.0 for t in torques[5:]]) == pytest.approx(4.0, rel=0.5)
    # The pitch reads the state plus the episode's bias plus noise; the last action follows the readings.
    assert np.mean(readings) == pytest.approx(bias, abs=0.002) and np.std(readings) == pytest.approx(0.003, rel=0.4)
    assert obs[-2:].tolist() == [0.0, 0.0]
    assert TwoWheelEnv(**NOISY).observation_space.shape == (8,)


@pytest.mark.parametrize(("kwargs", "name"), [({"obs_noise": [0.1, 0.1]}, "obs_noise"), ({"tilt_bias": 2}, "tilt_bias"),
                                              ({"torque_noise": -1}, "torque_noise"),
                                              ({"action_delay": 1.5}, "action_delay"),
                                              ({"observe_actions": -1}, "observe_actions")])
def test_bad_disturbances_are_refused_naming_them(kwargs, name):
    """(And a noisy, late machine still passes both checkers, pickles and copies.)"""
    noisy = TwoWheelEnv(goal="path", **NOISY)
    gym_check_env(noisy, skip_render_check=True)
    sb3_check_env(TwoWheelEnv(**NOISY), warn=True)
    noisy.reset(seed=0)
    noisy.step(np.array([0.1, 0.2], dtype=np.float32))
    twin, clone = copy.deepcopy(noisy), pickle.loads(pickle.dumps(noisy))
    a = np.array([0.2, -0.1], dtype=np.float32)
    np.testing.assert_array_equal(twin.step(a)[0], clone.step(a)[0])
    with pytest.raises(ValueError, match=name):
        TwoWheelEnv(**kwargs)


# The robust models: SegwayPathRobust-v0 -------------------------------------------------------------

ROBUST = TWO_WHEEL_DEFAULTS["SegwayPathRobust-v0"]
MISMATCHED = {**ROBUST, "param_ranges": {**ROBUST["param_ranges"], "wheel_radius_difference": [-0.004, 0.004]}}
"""The robust machines with a left/right tyre mismatch drawn as well."""


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_robust_batch_of_one_is_the_single_env_across_resets(backend):
    """Machines, pushes, lagging motors and every draw: a batch of one and the single env ride the same
    episodes, through autoresets (the batch) and resets (the single env)."""
    horizon = 250
    env, vec = TwoWheelEnv(**ROBUST), TwoWheelVectorEnv(1, max_episode_steps=horizon, backend=backend, **ROBUST)
    # numba's sine (2 ulp) and fused multiply-adds differ from math's by 1e-16 a step; the upright machine is
    # unstable, so that grows as exp(sqrt(g/h)·t), some thousand times over an episode of 250 steps.
    tolerance = 1e-12 if backend == "numpy" else 1e-10
    policy = two_wheel_baselines.two_wheel_baseline("lqr", ROBUST)
    obs, info = env.reset(seed=5)
    batch_obs, batch_info = vec.reset(seed=5)
    np.testing.assert_array_equal(batch_obs[0], obs)
    assert {k: v[0] for k, v in batch_info["params"].items()} == info["params"]
    machines, pushes, steps = [info["params"]], 0, 0
    for _ in range(4 * (horizon + 1) + 3):
        action = policy(obs)
        batch_obs, batch_reward, batch_terminated, batch_truncated, batch_info = vec.step(action[None])
        if steps == horizon:  # the batch restarts this env now (its action ignored); the single env resets
            obs, info = env.reset()
            machines.append(info["params"])
            assert vec.machines == {k: np.array([v]) for k, v in info["params"].items()}
            steps = 0
        else:
            obs, reward, terminated, _, info = env.step(action)
            steps += 1
            assert batch_reward[0] == pytest.approx(reward, abs=tolerance) and batch_terminated[0] == terminated
            assert batch_truncated[0] == (steps == horizon) and not terminated
            for key, value in info.items():
                assert batch_info[key][0] == pytest.approx(value, abs=1e-9), key
            pushes += info["push_force_x"] != 0.0
        np.testing.assert_allclose(vec.state[0], env.state, rtol=0, atol=tolerance)
        np.testing.assert_allclose(batch_obs[0], obs, rtol=0, atol=1e-6)
    assert len(machines) == 5 and len({m["body_mass"] for m in machines}) == 5
    assert pushes > 0


def test_the_robust_machines_pushes_and_motors_are_what_the_arguments_say():
    ranges = ROBUST["param_ranges"]
    kwargs = {**ROBUST, "push_rate": 2.0}  # pushes every half second, so that a few episodes show many
    env, policy = TwoWheelEnv(**kwargs), two_wheel_baselines.two_wheel_baseline("lqr", kwargs)
    masses, angles, magnitudes, starts = [], [], [], 0
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        for name, (low, high) in ranges.items():
            assert low <= info["params"][name] <= high, name
        assert env.params.as_dict() == info["params"]
        masses.append(info["params"]["body_mass"])
        pushing = False
        for _ in range(300):
            obs, _, terminated, _, info = env.step(policy(obs))
            force = np.hypot(info["push_force_x"], info["push_force_y"])
            if force > 0 and not pushing:
                starts += 1
                magnitudes.append(force)
                angles.append(math.atan2(info["push_force_y"], info["push_force_x"]))
            pushing = force > 0
            if terminated:
                break
    assert np.ptp(masses) > 0.5 * np.ptp(ranges["body_mass"])
    assert starts > 20 and all(50.0 <= m <= 150.0 for m in magnitudes)
    assert {int(a // (math.pi / 2)) for a in angles} == {-2, -1, 0, 1}  # from every side
    # Each motor lags its command (20 ms): the first step's torque is a fraction of it; none of the machine's
    # torque noise or delay here, so it is exact.
    env = TwoWheelEnv(**{**ROBUST, "torque_noise": 0.0, "action_delay": 0, "param_ranges": {}})
    env.reset(seed=0)
    *_, info = env.step(np.array([1.0, -0.5], dtype=np.float32))
    lag = 1.0 - math.exp(-0.01 / 0.02)
    assert info["left_torque"] == pytest.approx(100.0 * lag) and info["right_torque"] == pytest.approx(-50.0 * lag)


@pytest.mark.parametrize(("kwargs", "name"), [({"param_ranges": {"body_length": [1, 2]}}, "TwoWheelParams"),
                                              ({"param_ranges": {"body_mass": [2, 1]}}, "param_ranges"),
                                              ({"motor_time_constant": -0.1}, "motor_time_constant"),
                                              ({"push_rate": -1}, "push_rate"),
                                              ({"push_force": [100, 50]}, "push_force"),
                                              ({"push_duration": 0}, "push_duration"),
                                              ({"param_ranges": {"wheel_radius_difference": [-0.1, 0.0]}},
                                               r"param_ranges\['wheel_radius_difference'\]"),
                                              ({"param_ranges": {"wheel_radius": [0.01, 0.02],
                                                                 "wheel_radius_difference": [0.0, 0.03]}},
                                               "smallest wheel_radius")])
def test_bad_robust_arguments_are_refused_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TwoWheelEnv(goal="path", **kwargs)
    with pytest.raises(ValueError, match=name):
        TwoWheelVectorEnv(2, goal="path", **kwargs)


def test_a_push_is_drawn_as_an_arrow_over_the_body():
    from segway_gym.envs.core.drawing import PUSH

    env = gym.make("SegwayPathRobust-v0", render_mode="rgb_array", push_rate=5.0)
    env.reset(seed=0)
    pushed = unpushed = None
    for _ in range(300):
        *_, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
        frame = env.render()
        if info["push_force_x"] or info["push_force_y"]:
            pushed = frame
        else:
            unpushed = frame
        if terminated or (pushed is not None and unpushed is not None):
            break
    assert (pushed == PUSH).all(axis=-1).sum() > 50 and not (unpushed == PUSH).all(axis=-1).any()


BACKEND_CASES = {**{env_id: TWO_WHEEL_DEFAULTS[env_id] for env_id in IDS},
                 # what no id turns on: noise on motors that do not lag, a delay, past actions observed, a bias
                 "ride, noisy motors without lag": {"goal": "ride", "torque_noise": 3.0, "action_delay": 1,
                                                    "observe_actions": 2, "tilt_bias": 0.02,
                                                    "obs_noise": [0.01, 0.0, 0.05, 0.0]},
                 "path, delayed, pushed": {"goal": "path", "action_delay": 2, "observe_actions": 1,
                                           "push_rate": 1.0, "substeps": 2}}


@pytest.mark.parametrize("case", BACKEND_CASES)
def test_numpy_and_numba_backends_agree(case):
    """The compiled passes are the numpy step's functions with trig's sine: every state, observation, reward,
    end and info value the same to 1e-12 over 200 steps of wild actions, falls and autoresets included (the
    new episodes' paths built in the compiled pass); and a numba batch pickles."""
    n = 300
    envs = [TwoWheelVectorEnv(n, max_episode_steps=80, backend=b, **BACKEND_CASES[case])
            for b in ("numpy", "numba")]
    assert [env.backend for env in envs] == ["numpy", "numba"]
    outputs = [env.reset(seed=5) for env in envs]
    np.testing.assert_array_equal(outputs[0][0], outputs[1][0])
    ends = 0
    for action in np.random.default_rng(11).uniform(-1.5, 1.5, (200, n, 2)):
        ends += step_backends_alike(envs, action).sum()
    assert ends > n
    np.testing.assert_allclose(envs[0].paths if envs[0].paths is not None else 0.0,
                               envs[1].paths if envs[1].paths is not None else 0.0, rtol=0, atol=1e-12)
    clone = pickle.loads(pickle.dumps(envs[1]))
    action = np.full((n, 2), 0.1)
    np.testing.assert_array_equal(clone.step(action)[0], envs[1].step(action)[0])


@pytest.mark.parametrize("case", BACKEND_CASES)
def test_the_single_envs_compiled_step_is_its_python_step(case):
    """backend="numba" compiles the single env's step from the same functions (with libm's sine, as math's):
    every state, observation, reward, end and info value the same to 1e-12 over 400 steps of wild actions,
    through falls and resets (new paths, commands and machines); its clones step on alike."""
    envs = [TwoWheelEnv(backend=backend, **BACKEND_CASES[case]) for backend in ("python", "numba")]
    assert [env.backend for env in envs] == ["python", "numba"]
    starts = [env.reset(seed=5) for env in envs]
    np.testing.assert_array_equal(starts[0][0], starts[1][0])
    ends = 0
    for step, action in enumerate(np.random.default_rng(11).uniform(-1.5, 1.5, (400, 2))):
        (o1, r1, te1, _, i1), (o2, r2, te2, _, i2) = (env.step(action) for env in envs)
        np.testing.assert_allclose(envs[0].state, envs[1].state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-9)
        assert abs(r1 - r2) <= 1e-12 and te1 == te2 and set(i1) == set(i2)
        for key in i1:
            np.testing.assert_allclose(i1[key], i2[key], rtol=1e-12, atol=1e-9, err_msg=key)
        if te1:
            ends += 1
            resets = [env.reset() for env in envs]
            np.testing.assert_allclose(resets[0][0], resets[1][0], rtol=1e-6, atol=1e-9)
            if envs[0].path is not None:
                np.testing.assert_allclose(envs[0].path, envs[1].path, rtol=0, atol=1e-12)
        if step == 200:
            for clone in (pickle.loads(pickle.dumps(envs[1])), copy.deepcopy(envs[1])):
                assert clone.backend == "numba"
                np.testing.assert_array_equal(clone.step(action)[0], copy.deepcopy(envs[1]).step(action)[0])
    assert ends >= 5


def test_the_single_env_backend_is_checked():
    with pytest.raises(ValueError, match="backend must be one of"):
        TwoWheelEnv(backend="numpy")  # the batch's name: a single env steps in Python floats or compiled
    env = gym.make("SegwayPath-v0", backend="numba")
    assert env.unwrapped.backend == "numba" and env.unwrapped.task == gym.make("SegwayPath-v0").unwrapped.task


CACHE_PROBE = """
import numpy as np
from segway_gym import TwoWheelEnv, TwoWheelVectorEnv
from segway_gym.envs.two_wheel import kernels as kernels
env = TwoWheelVectorEnv(8, backend="numba", num_threads=1, goal="path", max_episode_steps=3)
env.reset(seed=0)
for _ in range(5):  # an end at step 3, then a restart with a new path
    env.step(np.zeros((8, 2)))
for goal in ("path", "ride"):  # the single env's compiled step
    single = TwoWheelEnv(goal=goal, backend="numba")
    single.reset(seed=0)
    single.step(np.zeros(2))
print(sum(sum(kernel.stats.cache_misses.values()) for kernel in (kernels.mechanics, kernels.observe,
                                                                 kernels.build_path, kernels.step_one,
                                                                 kernels.search_path)))
"""


def test_the_compiled_passes_load_from_numba_cache_in_a_new_process():
    """A second process compiles nothing, the batch's passes nor the single env's step: a kernel whose cache
    key changed from process to process (a dispatcher in a closure cell did) would cost every user a minute
    of compiling at every start."""
    import subprocess
    import sys

    runs = [subprocess.run([sys.executable, "-c", CACHE_PROBE], capture_output=True, text=True, check=True)
            for _ in range(2)]
    assert runs[1].stdout.split()[-1] == "0", runs[1].stdout + runs[1].stderr


def test_the_batch_backend_is_chosen_and_checked():
    assert TwoWheelVectorEnv(4).backend == "numpy" and TwoWheelVectorEnv(256).backend == "numba"  # "auto"
    assert gym.make_vec("SegwayPath-v0", num_envs=2, backend="numba").unwrapped.backend == "numba"
    with pytest.raises(ValueError, match="backend must be one of"):
        TwoWheelVectorEnv(2, backend="cuda")
    with pytest.raises(ValueError, match="num_threads"):
        TwoWheelVectorEnv(2, backend="numba", num_threads=0)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_tyre_mismatch_is_drawn_per_episode_and_the_batch_is_each_machine(backend):
    """param_ranges draws each episode's tyre difference; a batch of mismatched machines, on either backend,
    steps each env as the single env on its own machine does (the random draws other than the machines off)."""
    n = 6
    quiet = {**MISMATCHED, "torque_noise": 0.0, "obs_noise": [0.0] * 4, "tilt_bias": 0.0, "push_rate": 0.0}
    vec = TwoWheelVectorEnv(n, backend=backend, **quiet)
    obs, info = vec.reset(seed=4)
    differences = info[PARAMS_INFO]["wheel_radius_difference"]
    assert np.all(np.abs(differences) <= 0.004) and len(set(differences.tolist())) == n
    singles = []
    for i in range(n):
        single = TwoWheelEnv(**{**quiet, "param_ranges": None},
                             params={field: float(values[i]) for field, values in vec.machines.items()})
        single.reset(seed=0)
        _copy_episode(vec, i, single)
        singles.append(single)
    policy = two_wheel_baselines.two_wheel_baseline("lqr", quiet)
    going = np.ones(n, dtype=bool)
    for _ in range(100):
        action = np.array([policy(row) for row in obs])
        obs, _, terminated, _, _ = vec.step(action)
        for i in np.flatnonzero(going):
            single_terminated = singles[i].step(action[i])[2]
            np.testing.assert_allclose(vec.state[i], singles[i].state, rtol=0, atol=1e-10)
            assert single_terminated == terminated[i]
        going &= ~terminated  # the batch restarts an env that ended; the single env stops there
    assert going.all() and np.ptp(vec.state[:, 2]) > 1e-4  # LQR kept them up; their paths turned them apart


def test_a_diverging_state_ends_the_episode_alike_in_the_env_and_the_batch():
    """A state that has overflowed (here an infinite pitch rate, which only stepping on past an episode's end
    reaches) makes math.sin raise: the single env steps it as numpy does instead. Both end the episode with
    the worst reward, an observation inside the space and one warning, and the numpy batch gives the same
    numbers."""
    wild = (0.0, 0.0, 0.0, 0.1, 0.0, 0.0, np.inf)  # x, y, heading, pitch, speed, yaw rate, pitch rate
    single = TwoWheelEnv()
    single.reset(seed=0)
    single._state = wild
    action = np.array([0.3, -0.2], dtype=np.float32)
    with pytest.warns(UserWarning, match="diverged"):
        obs, reward, terminated, _, info = single.step(action)
    assert terminated and reward == 0.0 and single.observation_space.contains(obs)
    assert not np.all(np.isfinite(single.state)) and not np.isfinite(info["energy"])
    batch = TwoWheelVectorEnv(1, backend="numpy")
    batch.reset(seed=0)
    batch._state[:, 0] = wild
    with pytest.warns(UserWarning, match="diverged"):
        batch_obs, batch_reward, batch_terminated, _, _ = batch.step(action[None])
    assert batch_terminated[0] and batch_reward[0] == reward
    np.testing.assert_array_equal(batch_obs[0], obs)
    np.testing.assert_array_equal(batch.state[0], single.state)
