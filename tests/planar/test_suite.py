"""The robustness suite's grid: each condition builds the env it says, and the new axes change only their part."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from segway_gym.control.common import TILT_BIASES
from segway_gym.control.planar import suite
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.registration import ROBUST_DEFAULTS

SENSOR = ROBUST_DEFAULTS["obs_noise"]
LEVELS = (1.0, 10.0, 30.0, 50.0)


def cells(disturbance):
    found = [c for c in suite.robust_conditions() if c.disturbance == disturbance]
    assert found, disturbance
    return found


def task_of(condition) -> SegwayTask:
    return SegwayTask.from_kwargs(**condition.env_kwargs_on({}))


NOMINAL = SegwayTask.from_kwargs()
ROBUST = SegwayTask.from_kwargs(**ROBUST_DEFAULTS)


def test_labels_and_keys_are_unique_and_the_grid_keeps_its_ends():
    grid = suite.robust_conditions()
    assert len({c.label for c in grid}) == len({c.key for c in grid}) == len(grid)
    assert grid[0].label == "nominal" and grid[-1].label == "robust default"


def test_imu_noise_cells_are_the_old_sensor_noise_cells():
    # The cells that were "sensor noise" until it covered the whole sensor: earlier tables stay comparable.
    for condition, k in zip(cells("IMU noise"), LEVELS, strict=True):
        assert condition.level == k and condition.key == f"imu_noise_{k:g}_robust"
        assert condition.env_kwargs == {"obs_noise": [k * std for std in SENSOR]}
        task = task_of(condition)
        assert task.sensor.position_resolution == 0.0 and task.sensor.tilt_bias == 0.0
        assert task.sensor.obs_noise[0] == 0.0  # the position stays exact: what a filter can rebuild from


@pytest.mark.parametrize("disturbance, base", [("sensor noise", NOMINAL), ("robust, sensor", ROBUST)])
def test_sensor_cells_scale_every_part_of_the_sensor_and_nothing_else(disturbance, base):
    for condition, k in zip(cells(disturbance), LEVELS, strict=True):
        task = task_of(condition)
        assert task.sensor.obs_noise == pytest.approx([k * std for std in SENSOR])
        assert task.sensor.position_resolution == pytest.approx(k * ROBUST_DEFAULTS["position_resolution"])
        # The bias grows with the factor up to the tilt bias axis's worst level.
        assert task.sensor.tilt_bias == pytest.approx(min(k * ROBUST_DEFAULTS["tilt_bias"], max(TILT_BIASES)))
        assert dataclasses.replace(task, sensor=base.sensor) == base
    assert task_of(cells("robust, sensor")[0]) == ROBUST  # 1 × is the robust default itself


def test_machine_cells_widen_each_range_about_its_centre_with_the_robust_sensors():
    defaults = ROBUST_DEFAULTS["param_ranges"]
    for condition, k in zip(cells("robust, machines"), (1.0, 1.5, 2.0, 3.0), strict=True):
        task = task_of(condition)
        assert dataclasses.replace(task, machine=ROBUST.machine) == ROBUST
        ranges = {name: (low, high) for name, low, high in task.machine.param_ranges}
        assert set(ranges) == set(defaults)
        for name, (low, high) in ranges.items():
            centre, half = np.mean(defaults[name]), 0.5 * np.subtract(*defaults[name][::-1])
            assert high == pytest.approx(centre + k * half)
            assert low == pytest.approx(max(centre - k * half, suite.MACHINE_FLOOR * centre))
            assert low > 0
    assert task_of(cells("robust, machines")[0]) == ROBUST
    # At 3 × the inertia's range would reach below zero: it stops at the floor instead.
    widest = {name: low for name, low, _ in task_of(cells("robust, machines")[-1]).machine.param_ranges}
    assert widest["body_inertia"] == pytest.approx(suite.MACHINE_FLOOR * 28.0)


def test_every_machine_of_the_widest_range_can_be_simulated():
    env = gym.make("Segway-v0", **cells("robust, machines")[-1].env_kwargs_on({}))
    for seed in range(30):
        observation, _ = env.reset(seed=seed)
        for _ in range(5):
            observation, *_ = env.step(np.zeros(1, dtype=np.float32))
        assert np.isfinite(observation).all()
    env.close()


def test_no_reading_is_exact_in_the_whole_sensor_cells():
    condition = suite.conditions_named(["sensor_noise_50_robust"])[0]
    env = gym.make("Segway-v0", **condition.env_kwargs_on({}))
    env.reset(seed=4)
    step = 50 * ROBUST_DEFAULTS["position_resolution"]
    errors = []
    for _ in range(50):
        observation, *_ = env.step(np.zeros(1, dtype=np.float32))
        true = env.unwrapped.state
        assert observation[0] / step == pytest.approx(round(observation[0] / step), abs=1e-4)  # encoder counts
        errors.append(observation - true)
    assert (np.abs(errors) > 1e-6).any(axis=0).all()  # x too: the encoder's step hides it
    env.close()
