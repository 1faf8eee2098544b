"""The sensor curriculum: set_sensor on both envs, the stages, its checks, and a training run that follows it."""

import copy
import pickle

import numpy as np
import pytest

from segway_gym.envs import SegwayEnv, SegwayVectorEnv
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.registration import ROBUST_DEFAULTS
from segway_gym.rl.curriculum import SensorCurriculum

LOUDER = {"obs_noise": [0.0, 0.03, 0.2, 0.2], "tilt_bias": 0.1}


def rollout(env, steps=60, seed=5):
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for k in range(steps):
        action = np.full(env.action_space.shape, 0.3 * np.sin(k / 7), dtype=np.float32)
        obs, *_ = env.step(action)
        seen.append(obs)
    return np.array(seen)


@pytest.mark.parametrize("make", [lambda **kw: SegwayEnv(**kw),
                                  lambda **kw: SegwayVectorEnv(num_envs=3, backend="numpy", **kw),
                                  lambda **kw: SegwayVectorEnv(num_envs=3, backend="numba", **kw)],
                         ids=["single", "batch numpy", "batch numba"])
def test_set_sensor_gives_the_env_those_levels_were_built_with(make):
    # New levels from the first reset on: the same observations, draw for draw, as an env made with them.
    changed = make(**ROBUST_DEFAULTS)
    changed.set_sensor(**LOUDER)
    built = make(**{**ROBUST_DEFAULTS, **LOUDER})
    assert changed.task == built.task
    np.testing.assert_array_equal(rollout(changed), rollout(built))
    # And it survives pickling and copying with the new levels.
    for clone in (pickle.loads(pickle.dumps(changed)), copy.deepcopy(changed)):
        assert clone.task.sensor.tilt_bias == 0.1


def test_set_sensor_mid_episode_changes_only_the_noise_from_the_next_step():
    quiet, loud = SegwayEnv(**ROBUST_DEFAULTS), SegwayEnv(**ROBUST_DEFAULTS)
    for env in (quiet, loud):
        env.reset(seed=2)
        env.step(np.zeros(1, dtype=np.float32))
    loud.set_sensor(obs_noise=[0.0, 0.3, 2.0, 2.0])
    zero = np.zeros(1, dtype=np.float32)
    (a, *_), (b, *_) = quiet.step(zero), loud.step(zero)
    np.testing.assert_array_equal(quiet.state, loud.state)  # the physics is the same
    # The rates' readings (no bias on them) are the same draws, scaled by the new standard deviations.
    np.testing.assert_allclose((b[2:4] - loud.state[2:4]) / (a[2:4] - quiet.state[2:4]), 100.0, rtol=1e-4)


@pytest.mark.parametrize("levels, message", [
    ({"obs_noise": [0.01, 0.003, 0.02, 0.02]}, "keep noise on the same components (1, 2, 3)"),
    ({"obs_noise": [0.0, 0.0, 0.02, 0.02]}, "keep noise on the same components (1, 2, 3)"),
    ({"tilt_bias": 0.0}, "tilt_bias must stay above 0"),
    ({"tilt_bias": 2.0}, "tilt_bias must be"),
])
def test_set_sensor_refuses_what_would_change_the_draws_and_leaves_the_env_as_it_was(levels, message):
    env = SegwayVectorEnv(num_envs=2, **ROBUST_DEFAULTS)
    before = env.task
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        env.set_sensor(**levels)
    assert env.task is before


def test_the_stages_climb_evenly_to_the_end_levels_and_stay():
    task = SegwayTask.from_kwargs(**ROBUST_DEFAULTS)
    curriculum = SensorCurriculum.from_spec({"obs_noise": [0.0, 0.3, 2.0, 2.0], "until": 0.5, "stages": 10},
                                            task, total_steps=10_000)
    stages = [curriculum.stage(steps) for steps in range(0, 10_001, 100)]
    assert stages == sorted(stages) and stages[0] == 0 and max(stages) == 10
    assert curriculum.stage(4_999) == 9 and curriculum.stage(5_000) == 10 and curriculum.stage(10_000) == 10
    assert curriculum.levels(0) == {"obs_noise": list(task.sensor.obs_noise), "tilt_bias": task.sensor.tilt_bias}
    assert curriculum.levels(10)["obs_noise"] == pytest.approx([0.0, 0.3, 2.0, 2.0])
    assert curriculum.levels(10)["tilt_bias"] == task.sensor.tilt_bias  # not named: kept
    noise = [curriculum.levels(s)["obs_noise"][1] for s in range(11)]
    np.testing.assert_allclose(np.diff(noise), (0.3 - 0.003) / 10)


@pytest.mark.parametrize("spec, message", [
    ({}, "curriculum must be a mapping"),
    ([1], "curriculum must be a mapping"),
    ({"until": 0.5}, "must name a level to grow"),
    ({"tilt_bias": 0.1, "speed": 2}, "unknown key 'speed'"),
    ({"tilt_bias": 0.1, "until": 0}, "until must be a fraction"),
    ({"tilt_bias": 0.1, "stages": 0}, "curriculum stages must be"),
    ({"obs_noise": [1, 2]}, "curriculum obs_noise must be"),
])
def test_a_bad_curriculum_is_refused_by_name(spec, message):
    with pytest.raises(ValueError, match=message):
        SensorCurriculum.from_spec(spec, SegwayTask.from_kwargs(**ROBUST_DEFAULTS), total_steps=1000)


@pytest.mark.slow
def test_a_training_run_follows_the_curriculum_and_evaluates_on_the_tasks_own_levels(tmp_path):
    from segway_gym.rl import experiment
    from segway_gym.rl.config import new_config, task_kwargs
    from segway_gym.rl.folder import RunFolder

    end = [0.0, 0.03, 0.2, 0.2]
    config = new_config("ppo", "SegwayRobust-v0", [], 0, "batched", "cpu", 1, None,
                                   ["n_steps:64", "batch_size:256", f"curriculum:{{obs_noise: {end}, until: 0.5, "
                                    f"stages: 4}}"], timesteps=2048, n_envs=4, eval_freq=256, eval_episodes=2)
    seen = []
    make_callback = experiment.make_callback

    def watched(*args, **kwargs):
        callback = make_callback(*args, **kwargs)
        on_step = callback._on_step

        def step():
            seen.append((callback.num_timesteps, callback.training_env.get_attr("task")[0].sensor.obs_noise))
            return on_step()
        callback._on_step = step
        return callback

    experiment.make_callback = watched
    try:
        _, folder, callback = experiment.run(config, tmp_path / "run", progress_bar=False, say=lambda line: None)
    finally:
        experiment.make_callback = make_callback
    start = ROBUST_DEFAULTS["obs_noise"]
    assert seen[0][1] == pytest.approx(start)
    assert all(noise == pytest.approx(end) for steps, noise in seen if steps > 1024 + 256)  # a rollout after
    phis = [noise[1] for _, noise in seen]
    assert phis == sorted(phis) and len(set(phis)) == 5  # four stages past the start
    progress = [row["curriculum_progress"] for row in RunFolder(folder).evaluations()]
    assert float(progress[0]) < 1.0 and float(progress[-1]) == 1.0
    assert callback.curriculum.levels(0)["obs_noise"] == pytest.approx(start)
    # The evaluations keep the task's own sensor: SegwayRobust-v0's.
    assert task_kwargs(config)["obs_noise"] == start
