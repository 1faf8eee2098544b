"""The two-wheeled MPC (``mpc`` on SegwayTurn-v0 and the path ids): its path from the observation, its rides."""

import math

import numpy as np
import pytest

from segway_gym.control.two_wheel import evaluation
from segway_gym.control.two_wheel.baselines import TWO_WHEEL_BASELINES, two_wheel_baseline
from segway_gym.envs.registration import env_kwargs
from segway_gym.envs.two_wheel.task import TwoWheelTask

casadi = pytest.importorskip("casadi")

from segway_gym.control.planning import MPCSettings  # noqa: E402
from segway_gym.control.two_wheel.mpc import TwoWheelMPC, along_path  # noqa: E402

PATH = TwoWheelTask.from_kwargs(**env_kwargs("SegwayPath-v0"))
SHORT = MPCSettings(horizon=10, hold=4, handover=False)


def test_the_path_is_read_from_the_observation_in_the_machines_frame():
    policy = TwoWheelMPC(PATH, SHORT)
    # 0.1 m to the left of a straight path along the machine's own heading: the path lies 0.1 m to its right.
    observation = np.zeros(PATH.observation_space().shape[0])
    observation[4] = 0.1
    observation[6:] = np.column_stack([PATH.path.lookahead, np.full(4, -0.1)]).ravel()
    points = policy.reference_points(observation)
    assert points == pytest.approx(np.array([[0.0, -0.1], *[[d, -0.1] for d in PATH.path.lookahead]]))
    assert policy.reference_headings(observation, points) == pytest.approx(np.zeros(5))
    # Turned 0.3 rad left of the path (heading error 0.3), on it: the path heads 0.3 rad to the right.
    observation[4], observation[5] = 0.0, 0.3
    ahead = [(d * math.cos(-0.3), d * math.sin(-0.3)) for d in PATH.path.lookahead]
    observation[6:] = np.ravel(ahead)
    points = policy.reference_points(observation)
    assert points[0] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert policy.reference_headings(observation, points) == pytest.approx(np.full(5, -0.3))


def test_the_polyline_weights_interpolate_as_numpy_does():
    knots = np.array([0.0, 0.5, 1.0, 2.0, 3.0])
    values = np.array([0.3, -0.2, 0.7, 1.5, -1.0])
    arc = casadi.SX.sym("s", 1, 7)
    weights = casadi.Function("w", [arc], [along_path(arc, knots)])
    at = np.array([[-0.5, 0.0, 0.25, 0.9, 1.5, 2.999, 4.0]])
    interpolated = values @ np.asarray(weights(at))
    assert interpolated == pytest.approx(np.interp(at[0], knots, values))


def test_it_rides_the_commands_within_the_motor_limits():
    kwargs = env_kwargs("SegwayTurn-v0")
    policy = TwoWheelMPC(TwoWheelTask.from_kwargs(**kwargs), SHORT)
    rollouts = evaluation.rollout(policy, kwargs, episodes=2, seed=4, max_steps=300)
    metrics = evaluation.summarize(rollouts)
    assert metrics["success_rate"] == 1.0 and metrics["rms_yaw_rate_error"] < 0.3
    assert np.nanmax(rollouts.torque) <= PATH.params.max_torque * (1 + 1e-6)
    assert policy.stats.solves == 600 and policy.stats.fallbacks == 0


def test_on_a_path_it_keeps_closer_than_pure_pursuit():
    kwargs = env_kwargs("SegwayPath-v0")
    policy = TwoWheelMPC(PATH, MPCSettings(horizon=20, hold=4, handover=False))
    planned = evaluation.summarize(evaluation.rollout(policy, kwargs, episodes=1, seed=7, max_steps=500))
    pursued = evaluation.summarize(evaluation.rollout(two_wheel_baseline("lqr", kwargs), kwargs, episodes=1,
                                                      seed=7, max_steps=500))
    assert planned["success_rate"] == pursued["success_rate"] == 1.0
    assert planned["rms_cross_track"] < pursued["rms_cross_track"]
    assert planned["mean_progress"] > pursued["mean_progress"]


def test_by_name_on_the_robust_path_it_predicts_through_the_delay():
    kwargs = env_kwargs("SegwayPathRobust-v0")
    assert "mpc" in TWO_WHEEL_BASELINES
    policy = two_wheel_baseline("mpc", kwargs)
    assert isinstance(policy, TwoWheelMPC) and policy.delay == 1
    assert policy.settings.handover is False  # it plans every step
    metrics = evaluation.summarize(evaluation.rollout(policy, kwargs, episodes=1, seed=2, max_steps=300))
    assert metrics["success_rate"] == 1.0


def test_bad_settings_and_observations_are_refused():
    with pytest.raises(ValueError, match="model must be 'nonlinear'"):
        TwoWheelMPC(PATH, MPCSettings(model="linear"))
    with pytest.raises(ValueError, match="settings must be an MPCSettings"):
        TwoWheelMPC(PATH, {"horizon": 5})
    with pytest.raises(ValueError, match=r"observation must have shape \(14,\)"):
        TwoWheelMPC(PATH, SHORT)(np.zeros(6))


def test_without_casadi_the_baseline_says_which_extra_to_install(monkeypatch):
    from segway_gym.errors import PolicyError

    monkeypatch.setitem(__import__("sys").modules, "casadi", None)  # import casadi now fails
    with pytest.raises(PolicyError, match=r"segway-gym\[optimal\]"):
        two_wheel_baseline("mpc", env_kwargs("SegwayPath-v0"))


def test_a_prediction_that_diverges_falls_back_to_lqr_and_is_counted():
    # At a 0.5 s step the plan's RK4 diverges and CasADi refuses the QP it makes: a failed solve, not a traceback.
    task = TwoWheelTask.from_kwargs(goal="ride", dt=0.5)
    policy = TwoWheelMPC(task, SHORT)
    observation = np.array([0.05, 0.1, 0.2, 0.0, 1.0, 0.3], dtype=np.float32)
    assert np.array_equal(policy(observation), policy.lqr(observation))
    assert policy.stats.failed == policy.stats.solves == 1
