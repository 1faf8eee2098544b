"""The Kalman filter and ``lqg``: the gain is the Riccati recursion's limit, the filter is consistent with its
own model, and in front of LQR it sees through the noise and the bias that LQR cannot."""

import numpy as np
import pytest

from segway_gym.control.common import designed_for
from segway_gym.control.planar import baselines, controllers, evaluation, suite
from segway_gym.control.planar.estimation import LQG, SteadyStateKalman, kalman_design, lqg, push_mean_square
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.registration import ROBUST_DEFAULTS

NOISY = SegwayTask.from_kwargs(obs_noise=[0.0, 0.03, 0.2, 0.2], tilt_bias=0.1, position_resolution=0.015,
                               motor_time_constant=0.05, torque_noise=4.0)


def robust_design_tasks():
    return [SegwayTask(), NOISY, SegwayTask.from_kwargs(**designed_for(ROBUST_DEFAULTS))]


@pytest.mark.parametrize("task", robust_design_tasks(), ids=["nominal", "noisy", "robust"])
def test_the_gain_is_the_limit_of_the_kalman_recursion(task):
    design = kalman_design(task)
    a, c, q, r = design.a, design.c, design.process_covariance, design.reading_covariance
    prior = np.eye(design.size)  # any start: the recursion forgets it
    for _ in range(20000):
        gain = prior @ c.T @ np.linalg.inv(c @ prior @ c.T + r)
        posterior = (np.eye(design.size) - gain @ c) @ prior
        prior = a @ posterior @ a.T + q
    # The bias's slow mode converges slowly: 20000 steps leave the recursion 1e-4 short of its limit.
    np.testing.assert_allclose(design.prior_covariance, prior, rtol=1e-3, atol=1e-12)
    np.testing.assert_allclose(design.gain, gain, rtol=1e-3, atol=1e-9)
    assert np.all(np.abs(design.observer_eigenvalues) < 1.0)


def test_the_model_holds_the_motor_and_the_bias_where_the_task_has_them():
    assert kalman_design(SegwayTask()).size == 5  # x, phi, x_dot, phi_dot, bias
    design = kalman_design(NOISY)
    assert design.size == 6  # and the lagging motor's torque
    assert design.c[1].tolist() == [0, 1, 0, 0, 0, 1]  # the IMU reads phi + b
    # Quantisation is uniform noise of variance step²/12 on x; the other readings get the sensor's noise.
    np.testing.assert_allclose(np.diag(design.reading_covariance), [0.015**2 / 12, 0.03**2, 0.2**2, 0.2**2])


def test_the_filter_is_consistent_with_its_own_model():
    # Simulate the filter's own linear model with its own noises: the error scatters as its covariance says.
    design = kalman_design(NOISY)
    rng = np.random.default_rng(0)
    runs, steps = 400, 600
    process = np.linalg.cholesky(design.process_covariance + 1e-18 * np.eye(design.size))
    reading = np.linalg.cholesky(design.reading_covariance)
    truth = np.zeros((runs, design.size))  # a start as the filter's first step assumes: the motor at rest
    truth[:, :4] = rng.uniform(-1.0, 1.0, (runs, 4)) * NOISY.reset_noise
    truth[:, -1] = rng.uniform(-NOISY.sensor.tilt_bias, NOISY.sensor.tilt_bias, runs)
    kalman = SteadyStateKalman(design)
    kalman.reset(runs)
    errors = []
    for t in range(steps):
        y = truth @ design.c.T + rng.standard_normal((runs, 4)) @ reading.T
        estimate = kalman.update(y).copy()
        if t >= steps // 2:
            errors.append(estimate - truth)
        command = rng.uniform(-0.2, 0.2, runs)
        kalman.predict(command)
        noise = rng.standard_normal((runs, design.size)) @ process.T
        truth = truth @ design.a.T + command[:, None] * design.b[:, 0] + noise
    posterior = (np.eye(design.size) - design.gain @ design.c) @ design.prior_covariance
    measured = np.cov(np.concatenate(errors).T)
    np.testing.assert_allclose(np.diag(measured), np.diag(posterior), rtol=0.1)


def test_a_first_reading_is_weighed_against_the_starts():
    kalman = SteadyStateKalman(kalman_design(SegwayTask()))
    kalman.reset(1)
    exact = np.array([[0.05, -0.08, 0.02, 0.07]])
    # Exact readings, no bias: the estimate is the reading.
    np.testing.assert_allclose(kalman.update(exact)[0, :4], exact[0], atol=1e-6)
    noisy = SteadyStateKalman(kalman_design(SegwayTask.from_kwargs(obs_noise=[0, 0.15, 1.0, 1.0])))
    noisy.reset(1)
    estimate = noisy.update(exact)[0]
    assert abs(estimate[3]) < 0.1 * abs(exact[0, 3])  # a rate read with 1 rad/s of noise says little about a start


def test_lqg_equals_lqr_delay_where_the_readings_are_exact():
    task = SegwayTask.from_kwargs(motor_time_constant=0.1, action_delay=2)
    starts = evaluation.start_states({}, 8, seed=1)
    kwargs = {"motor_time_constant": 0.1, "action_delay": 2}
    a = evaluation.rollout(controllers.lqr_delay(task), kwargs, starts)
    b = evaluation.rollout(lqg(task), kwargs, starts)
    # Not equal: the filter also estimates the motor's torque and a bias it cannot rule out, from readings it
    # trusts to 1e-4, so the paths differ by millimetres while the cost agrees to 0.1%.
    for name in ("x", "phi", "x_dot"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=5e-3, equal_nan=True)
    costs = [evaluation.summarize(r)["mean_cost"] for r in (a, b)]
    assert costs[1] == pytest.approx(costs[0], rel=1e-3)


def test_a_batch_filters_each_env_on_its_own():
    observations = np.random.default_rng(3).normal(0.0, 0.05, (30, 5, 4))
    batch = lqg(NOISY)
    batch.reset(5)
    together = np.stack([batch(o) for o in observations])
    for k in range(5):
        single = lqg(NOISY)
        alone = np.stack([single(o[k]) for o in observations])
        np.testing.assert_allclose(together[:, k], alone, atol=1e-6)


def test_lqg_estimates_the_bias_and_balances_where_lqr_falls():
    conditions = suite.conditions_named(["imu_noise_50_robust", "tilt_bias_0_2_rad", "sensor_noise_50_robust"])
    result = suite.run_suite({"lqr": "lqr", "lqg": "lqg"}, episodes=20, seed=5, conditions=conditions)["results"]
    for label, cell in result.items():
        assert cell["lqg"]["success_rate"] == 1.0, label
        assert cell["lqr"]["success_rate"] < 1.0, label
        assert cell["lqg"]["mean_cost"] < 0.5 * cell["lqr"]["mean_cost"], label


def test_lqg_is_a_baseline_by_name_and_refuses_what_it_cannot_design():
    assert isinstance(baselines.baseline("lqg", {"obs_noise": 0.01}), LQG)
    with pytest.raises(ValueError, match="model_noise"):
        kalman_design(SegwayTask(), model_noise=0.0)
    with pytest.raises(ValueError, match="bias_drift"):
        kalman_design(SegwayTask(), bias_drift=float("nan"))
    with pytest.raises(ValueError, match="regulates to the origin"):
        lqg(SegwayTask.from_kwargs(command="position"))


def test_pushes_enter_with_their_mean_square():
    task = SegwayTask.from_kwargs(push_rate=0.5, push_force=[100.0, 100.0], push_duration=0.2)
    assert push_mean_square(task) == pytest.approx(0.1 / 1.1 * 100.0**2)  # acting 0.2 s of each 2.2 s
    assert push_mean_square(SegwayTask()) == 0.0
