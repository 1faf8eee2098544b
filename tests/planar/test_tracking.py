"""The tracking tasks (SegwayVelocity-v0, SegwayGoto-v0): commands, reward, both envs, the LQR trackers."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import segway_gym  # noqa: F401  (registers the ids)
from segway_gym import SegwayEnv, SegwayVectorEnv, ShapedReward
from segway_gym.control.planar import controllers
from segway_gym.envs.core import commands
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.registration import env_kwargs

TRACKING_IDS = ["SegwayVelocity-v0", "SegwayGoto-v0"]
BACKENDS = ["numpy", "numba"]
# Short holds and a ramp, so that a few hundred steps see many commands, and the last action observed.
BUSY = {"command_hold": [0.05, 0.3], "command_ramp": 4.0, "observe_actions": 1}


@pytest.mark.parametrize("env_id", TRACKING_IDS)
def test_registered_tracking_envs_pass_the_checkers_and_copy(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    low, high = env_kwargs(env_id)["command_range"]
    assert env.observation_space.shape == (5,)
    assert env.observation_space.low[4] == low and env.observation_space.high[4] == high
    obs, info = env.reset(seed=1)
    assert low <= obs[4] <= high and info["command"] == pytest.approx(obs[4])
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        np.testing.assert_array_equal(clone.step(np.array([0.1], np.float32))[0],
                                      copy.deepcopy(env).step(np.array([0.1], np.float32))[0])


@pytest.mark.parametrize("env_id", TRACKING_IDS)
def test_the_same_seed_gives_the_same_commands(env_id):
    def commands_seen(seed):
        env = gym.make(env_id, **BUSY)
        env.reset(seed=seed)
        return [env.step(np.zeros(1, np.float32))[4]["command"] for _ in range(200)]

    assert commands_seen(3) == commands_seen(3)
    assert commands_seen(3) != commands_seen(4)


def test_a_schedule_holds_each_level_for_a_drawn_time_then_the_last():
    model = commands.CommandModel(command="velocity", command_range=(-1.0, 2.0), command_hold=(0.5, 1.0),
                                  command_horizon=3.0)
    assert model.segments == 7 and model.draws == 14
    starts, levels = model.from_uniforms(np.random.default_rng(0).random((5, model.draws)), dt=0.01)
    assert starts.shape == levels.shape == (7, 5)
    holds = np.diff(starts, axis=0)
    assert np.all(starts[0] == 0) and np.all((holds >= 50) & (holds <= 100))
    assert np.all((levels >= -1.0) & (levels <= 2.0))
    for i in range(5):
        assert commands.level_at(0, starts[:, i], levels[:, i]) == levels[0, i]
        assert commands.level_at(starts[3, i] - 1, starts[:, i], levels[:, i]) == levels[2, i]
        assert commands.level_at(10**6, starts[:, i], levels[:, i]) == levels[-1, i]  # past the horizon
    batch = commands.level_at(starts[2], starts, levels)
    np.testing.assert_array_equal(batch, levels[2])


@pytest.mark.parametrize("dt", [0.01, 0.02, 0.005])
def test_the_commands_last_the_whole_registered_episode_at_any_dt(dt):
    """The episode is MAX_EPISODE_STEPS steps whatever dt is; the schedule covers all of it, not 10 s of it."""
    env = gym.make("SegwayVelocity-v0", dt=dt)
    assert env.spec.max_episode_steps == segway_gym.MAX_EPISODE_STEPS
    assert env.unwrapped.task.commands.command_horizon == pytest.approx(segway_gym.MAX_EPISODE_STEPS * dt)
    policy = controllers.lqr(env.unwrapped.task)
    changes_late = 0
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        seen = []
        for _ in range(segway_gym.MAX_EPISODE_STEPS):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            seen.append(info["command"])
            if terminated or truncated:
                break
        assert truncated and not terminated
        late = np.array(seen[len(seen) // 2:])  # the second half of the episode: 10 s of 20 s at dt = 0.02
        changes_late += int(np.count_nonzero(np.diff(late)))
    assert changes_late >= 5  # new commands every 2-4 s keep coming to the end (none after 10 s before)


def test_a_ramp_moves_the_reference_at_its_rate():
    env = SegwayEnv(command="velocity", command_range=[-1.5, 1.5], command_hold=[0.5, 0.5], command_ramp=2.0,
                    track_limit=1e6)
    env.reset(seed=0)
    seen = [env.step(np.zeros(1, np.float32))[4]["command"] for _ in range(300)]
    steps = np.abs(np.diff(seen))
    assert steps.max() == pytest.approx(2.0 * env.dt) and np.count_nonzero(steps) > 50


@pytest.mark.parametrize("kind, column", [("position", 0), ("velocity", 2)])
def test_the_cost_measures_the_error_to_the_command(kind, column):
    kwargs = {"command": kind, "command_range": [0.7, 0.7], "position_weight": 1.0, "velocity_weight": 1.0}
    env = SegwayEnv(**kwargs)
    state = np.zeros(4)
    state[column] = 0.7  # exactly at the reference
    _, info = env.reset(seed=0, options={"state": state})
    assert info["cost"] == 0.0 and info["command"] == 0.7
    state[column] = 0.2
    _, info = env.reset(seed=0, options={"state": state})
    term = "cost_position" if kind == "position" else "cost_velocity"
    assert info[term] == pytest.approx(0.25) and info["cost"] == pytest.approx(0.25)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("env_id", TRACKING_IDS)
def test_a_batch_of_one_is_the_single_env(env_id, backend):
    kwargs = env_kwargs(env_id, BUSY)
    single, batch = SegwayEnv(**kwargs), SegwayVectorEnv(1, backend=backend, max_episode_steps=10**6, **kwargs)
    obs, info = single.reset(seed=5)
    batch_obs, batch_info = batch.reset(seed=5)
    np.testing.assert_array_equal(obs, batch_obs[0])
    actions = np.random.default_rng(2).uniform(-0.3, 0.3, (400, 1)).astype(np.float32)
    episodes = 0
    for action in actions:
        obs, reward, terminated, _, info = single.step(action)
        batch_obs, batch_reward, batch_terminated, _, batch_info = batch.step(action[None])
        np.testing.assert_allclose(batch_obs[0], obs, rtol=1e-6, atol=1e-9)
        assert batch_reward[0] == pytest.approx(reward, abs=1e-12) and batch_terminated[0] == terminated
        assert batch_info["command"][0] == info["command"] and batch_info["cost"][0] == pytest.approx(info["cost"])
        if terminated:
            episodes += 1
            obs, _ = single.reset()
            np.testing.assert_array_equal(obs, batch.step(action[None])[0][0])
    assert episodes >= 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_backends_agree_on_a_batch_with_every_model_and_a_command(backend):
    kwargs = {**env_kwargs("SegwayRobust-v0"), **env_kwargs("SegwayGoto-v0"), **BUSY}
    reference = SegwayVectorEnv(6, backend="numpy", **kwargs)
    other = SegwayVectorEnv(6, backend=backend, **kwargs)
    a, b = reference.reset(seed=0)[0], other.reset(seed=0)[0]
    for action in np.random.default_rng(0).uniform(-0.5, 0.5, (300, 6, 1)):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
        a, b = reference.step(action)[0], other.step(action)[0]
    np.testing.assert_allclose(reference.state, other.state, rtol=0, atol=1e-12)


def test_shaped_reward_on_a_tracking_task_is_the_env_made_with_the_weights():
    shaped = ShapedReward(gym.make("SegwayGoto-v0", **BUSY), position_weight=1.0)
    direct = gym.make("SegwayGoto-v0", **BUSY, position_weight=1.0)
    shaped.reset(seed=0)
    direct.reset(seed=0)
    for action in np.random.default_rng(1).uniform(-0.2, 0.2, (100, 1)).astype(np.float32):
        assert shaped.step(action)[1] == direct.step(action)[1]


@pytest.mark.parametrize("kwargs, message", [
    ({"command": "speed"}, "command must be one of"),
    ({"command": "velocity", "command_range": [1.0, -1.0]}, "command_range must be"),
    ({"command": "velocity", "command_hold": [0.0, 1.0]}, "command_hold must be"),
    ({"command": "velocity", "command_ramp": -1.0}, "command_ramp must be"),
    ({"command": "position", "command_range": [-4.0, 4.0]}, "command_range must keep the targets inside"),
    ({"command": "velocity", "command_hold": [0.001, 1.0], "command_horizon": 100.0}, "command_horizon"),
])
def test_bad_command_arguments_name_themselves(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SegwayEnv(**kwargs)


def step_response(env_id: str, policy_name: str, target: float) -> tuple[np.ndarray, SegwayEnv]:
    """The tracked quantity (x_dot or x) over 10 s from rest, under one held command ``target``."""
    kwargs = env_kwargs(env_id, {"command_range": [target, target], "command_hold": [20.0, 20.0], "reset_noise": 0.0})
    task = SegwayTask.from_kwargs(**kwargs)
    policy = controllers.lqr(task) if policy_name == "lqr" else controllers.pd(task)
    env = SegwayEnv(**kwargs)
    obs, _ = env.reset(seed=0)
    column = commands.STATE_COLUMNS[task.commands.command]
    tracked = []
    for _ in range(1000):
        obs, _, terminated, _, _ = env.step(policy(obs))
        assert not terminated
        tracked.append(env.state[column])
    return np.array(tracked), env


def settling_time(tracked: np.ndarray, target: float, band: float, dt: float) -> float:
    outside = np.flatnonzero(np.abs(tracked - target) > band * abs(target))
    return (outside[-1] + 1) * dt if len(outside) else 0.0


def test_the_lqr_speed_tracker_reaches_a_step_command_without_error():
    """0 -> 1 m/s: within 2 % after 2.6 s, no overshoot, no steady-state error (an undamped, frictionless
    cruise is an equilibrium, so plain LQR on the error needs no integral). The wheel first rolls backwards,
    to lean the body into the run."""
    speed, env = step_response("SegwayVelocity-v0", "lqr", 1.0)
    assert settling_time(speed, 1.0, 0.02, env.dt) <= 2.6
    assert speed.max() <= 1.0 + 1e-3 and abs(speed[-1] - 1.0) < 1e-4
    assert speed.min() < -0.5  # non-minimum phase


def test_the_lqr_position_tracker_goes_to_a_target_and_stops():
    """0 -> 1 m: within 2 % after 3.8 s, overshoot under 2 cm, at rest within 1 mm at the end."""
    position, env = step_response("SegwayGoto-v0", "lqr", 1.0)
    assert settling_time(position, 1.0, 0.02, env.dt) <= 3.8
    assert position.max() - 1.0 < 0.02 and abs(position[-1] - 1.0) < 1e-3
    assert abs(env.state[2]) < 1e-3 and abs(env.state[1]) < 1e-3


def test_the_pd_baseline_goes_to_a_target_more_slowly():
    position, env = step_response("SegwayGoto-v0", "pid", 1.0)
    assert 3.8 < settling_time(position, 1.0, 0.02, env.dt) <= 8.0 and abs(position[-1] - 1.0) < 0.02


def test_trackers_read_the_command_column_and_refuse_what_they_cannot_do():
    task = SegwayTask.from_kwargs(**env_kwargs("SegwayVelocity-v0"))
    tracker = controllers.lqr(task)
    assert tracker.gain[0] == 0.0  # where it rides does not matter
    at_speed = np.array([[5.0, 0.0, 1.2, 0.0, 1.2], [-3.0, 0.0, 0.0, 0.0, 0.0]], dtype=np.float32)
    np.testing.assert_allclose(tracker(at_speed), 0.0, atol=1e-6)  # at the commanded speed, upright: no torque
    with pytest.raises(ValueError, match="command in observation column 4"):
        tracker(np.zeros(4))
    with pytest.raises(ValueError, match="lqr_delay regulates to the origin"):
        controllers.lqr_delay(task)


@pytest.mark.parametrize("env_id", TRACKING_IDS)
@pytest.mark.parametrize("batched", [False, True])
def test_frames_show_the_command(env_id, batched):
    from segway_gym.envs.core.drawing import COMMAND

    if batched:
        env = SegwayVectorEnv(1, render_mode="rgb_array", **env_kwargs(env_id))
    else:
        env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (400, 600, 3)
    assert np.all(frame == np.array(COMMAND, dtype=np.uint8), axis=-1).sum() > 50  # the flag or the speed marker
    env.close()


def test_the_view_follows_a_segway_on_an_open_path():
    env = SegwayEnv(render_mode="rgb_array", **env_kwargs("SegwayVelocity-v0"))
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
    at_start = env.render()
    env.unwrapped._state = (1000.0, 0.0, 0.0, 0.0)  # far down the path: the Segway is still in the frame
    far = env.render()
    body = np.array([70, 120, 200], dtype=np.uint8)
    assert np.all(far == body, axis=-1).sum() == np.all(at_start == body, axis=-1).sum() > 100
