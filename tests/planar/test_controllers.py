"""Baselines: LQR from the same dynamics and reward, PD, zero and random."""

import numpy as np
import pytest

from segway_gym.control.planar import controllers, evaluation
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.sim import physics


@pytest.mark.parametrize("kwargs", [{}, {"dt": 0.02}, {"tilt_weight": 1.0, "torque_weight": 1.0},
                                    {"params": {"body_mass": 40.0, "body_length": 1.0}}])
def test_lqr_closed_loop_is_stable(kwargs):
    task = SegwayTask.from_kwargs(**kwargs)
    design = controllers.lqr_design(task)
    assert np.all(np.abs(design.closed_loop_eigenvalues) < 1.0)
    # The continuous-time closed loop with the same gain is stable too.
    continuous = design.a - design.b @ design.gain.reshape(1, 4)
    assert np.all(np.linalg.eigvals(continuous).real < 0)


def test_lqr_discretisation_matches_the_nonlinear_step_near_upright():
    task = SegwayTask()
    design = controllers.lqr_design(task)
    state, action = np.array([0.01, 1e-4, -1e-3, 2e-4]), 0.002
    nonlinear = physics.integrate(tuple(state), action * task.params.max_torque, task.dt, 1, physics.model(task.params))
    linear = design.ad @ state + design.bd[:, 0] * action
    np.testing.assert_allclose(nonlinear, linear, atol=1e-8)


def test_lqr_weights_come_from_the_reward():
    task = SegwayTask.from_kwargs(tilt_weight=3.0, tilt_rate_weight=0.2, position_weight=0.4,
                                  velocity_weight=0.5, torque_weight=0.6)
    design = controllers.lqr_design(task)
    np.testing.assert_array_equal(np.diag(design.q), [0.4, 3.0, 0.5, 0.2])
    assert design.r[0, 0] == 0.6


def test_lqr_minimises_the_reward_cost_among_nearby_gains():
    task = SegwayTask()
    starts = evaluation.start_states({}, 20, 5) * 0.2  # small starts: no saturation, the linear regime
    best = evaluation.summarize(evaluation.rollout(controllers.lqr(task), {}, starts))["mean_cost"]
    gain = controllers.lqr_design(task).gain
    rng = np.random.default_rng(0)
    for _ in range(5):
        perturbed = controllers.LinearStateFeedback(gain * (1 + 0.2 * rng.standard_normal(4)))
        cost = evaluation.summarize(evaluation.rollout(perturbed, {}, starts))["mean_cost"]
        assert cost > best


def test_lqr_balances_every_default_start_and_zero_balances_none():
    starts = evaluation.start_states({}, 200, 0)
    lqr = evaluation.rollout(controllers.lqr(), {}, starts)
    zero = evaluation.rollout(controllers.ZeroPolicy(), {}, starts)
    assert lqr.success.all()
    assert not zero.success.any()


def test_lqr_region_of_attraction_contains_the_documented_neighbourhood():
    # Documented in docs/evaluate.md: LQR catches every start with |phi0| <= 0.3 rad and |phi_dot0| <= 0.5 rad/s.
    tilts, rates = np.linspace(-0.3, 0.3, 13), np.linspace(-0.5, 0.5, 11)
    assert evaluation.region_of_attraction(controllers.lqr(), {}, tilts, rates).all()
    # ...but not everything: far out it falls, so the map is informative.
    far = evaluation.region_of_attraction(controllers.lqr(), {}, np.array([0.45]), np.array([2.5]))
    assert not far.any()


def test_controllers_serve_single_observations_and_batches():
    obs = np.array([0.1, 0.05, 0.0, -0.1], dtype=np.float32)
    batch = np.stack([obs, -obs, obs * 10])
    for policy in (controllers.lqr(), controllers.pd(), controllers.ZeroPolicy(), controllers.RandomPolicy(0)):
        single = policy(obs)
        assert single.shape == (1,) and single.dtype == np.float32
        many = policy(batch)
        assert many.shape == (3, 1) and np.all(np.abs(many) <= 1.0)
    lqr = controllers.lqr()
    np.testing.assert_array_equal(lqr(batch)[0], lqr(obs))
    assert lqr(obs * 100)[0] in (-1.0, 1.0)  # saturated at the motor limit
    with pytest.raises(ValueError, match="observation"):
        lqr(np.zeros(3))


def test_pd_balances_the_default_starts():
    starts = evaluation.start_states({}, 50, 1)
    assert evaluation.rollout(controllers.pd(), {}, starts).success.all()


def test_random_policy_is_reproducible():
    a = controllers.RandomPolicy(3)(np.zeros((5, 4)))
    b = controllers.RandomPolicy(3)(np.zeros((5, 4)))
    np.testing.assert_array_equal(a, b)


def test_delay_aware_lqr_is_plain_lqr_without_a_delay_or_lag():
    task = SegwayTask()
    np.testing.assert_allclose(controllers.lqr_delay(task).gain, controllers.lqr_design(task).gain, rtol=1e-9)


@pytest.mark.parametrize("kwargs", [{"action_delay": 3}, {"motor_time_constant": 0.05},
                                    {"action_delay": 2, "motor_time_constant": 0.1}])
def test_delayed_model_matches_the_nonlinear_env_near_upright(kwargs):
    """The augmented linear model predicts the env's next state from the state, the lag and the actions in flight."""
    from segway_gym import SegwayEnv

    task = SegwayTask.from_kwargs(**kwargs)
    design = controllers.lqr_design(task)
    ad, bd = controllers.delayed_model(design, task.actuator.motor_time_constant, task.actuator.action_delay, task.dt)
    env = SegwayEnv(**kwargs)
    env.reset(options={"state": [0.001, 0.0005, 0.0, 0.0]})
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.005, 0.005, 12).astype(np.float32).astype(np.float64)  # what the env receives
    lagged = task.actuator.motor_time_constant > 0
    z = np.zeros(len(ad))
    z[:4] = env.state
    for a in actions:
        env.step(np.array([a], dtype=np.float32))
        z = ad @ z + bd[:, 0] * a
        np.testing.assert_allclose(env.state, z[:4], rtol=1e-4, atol=1e-8)  # linearisation error only
        if lagged:
            assert env.unwrapped._torque / 200 == pytest.approx(z[4], abs=1e-12)


def test_delay_aware_lqr_balances_where_plain_lqr_falls():
    kwargs = {"action_delay": 3, "motor_time_constant": 0.05}
    starts = evaluation.start_states(kwargs, 50, 0)
    task = SegwayTask.from_kwargs(**kwargs)
    delayed = controllers.lqr_delay(task)
    assert np.all(np.abs(delayed.closed_loop_eigenvalues) < 1)
    assert evaluation.rollout(delayed, kwargs, starts).success.all()
    assert not evaluation.rollout(controllers.lqr(task), kwargs, starts).success.any()


def test_delay_aware_lqr_keeps_one_memory_per_env_and_resets():
    policy = controllers.lqr_delay(SegwayTask.from_kwargs(action_delay=2))
    policy.reset(3)
    obs = np.array([[0.0, 0.1, 0.0, 0.0], [0.0, -0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    first = policy(obs)
    np.testing.assert_array_equal(policy._in_flight.values[:, 0], first[:, 0])
    assert first[2, 0] == 0.0 and first[0, 0] == -first[1, 0]
    policy.reset(3)
    np.testing.assert_array_equal(policy(obs), first)  # the same again after a reset
    assert policy(obs[0]).shape == (1,)  # one observation: a memory of one


def test_controllers_read_the_state_part_of_a_longer_observation():
    obs = np.array([[0.1, 0.05, 0.0, -0.1, 0.7, -0.2]])
    np.testing.assert_array_equal(controllers.lqr()(obs), controllers.lqr()(obs[:, :4]))
