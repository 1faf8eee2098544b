"""The nonlinear MPC (``mpc``): what theory says it must do, its constraints, its recoveries and its fallbacks."""

import sys

import numpy as np
import pytest

from segway_gym.control.planar import baselines, controllers, evaluation
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.registration import env_kwargs
from segway_gym.errors import PolicyError

pytest.importorskip("casadi")

from segway_gym.control.planar.mpc import NonlinearMPC, handover_rows  # noqa: E402
from segway_gym.control.planning import MPCSettings  # noqa: E402

TASK = SegwayTask()
HARD_START = (0.0, 0.225, 0.0, 2.0)
"""A start of evaluate.py's map that LQR loses and the packaged limit proves recoverable."""


def episode(policy, start, kwargs=None):
    """One episode from ``start`` on Segway-v0 (or ``kwargs``'s task): its rollout."""
    return evaluation.rollout(policy, kwargs or {}, np.array([start], dtype=np.float64))


@pytest.mark.parametrize("start", [(0.05, 0.02, -0.03, 0.04), (-0.1, 0.05, 0.1, -0.1)])
def test_on_the_linear_model_without_active_constraints_the_first_action_is_lqrs(start):
    # The Riccati terminal cost makes the finite horizon the infinite one: the unconstrained optimum's first
    # action is LQR's, for any horizon, once the plan is the model's own steps (hold 1).
    settings = MPCSettings(horizon=15, hold=1, model="linear", handover=False, start_iterations=2)
    policy = NonlinearMPC(TASK, settings)
    observation = np.array(start, dtype=np.float32)
    expected = float(np.clip(-controllers.lqr_design(TASK).gain @ observation.astype(np.float64), -1, 1))
    assert abs(expected) < 0.9  # the motor limit is not active...
    action = policy(observation)
    assert policy.stats.solves == 1 and policy.stats.fallbacks == 0
    assert action[0] == pytest.approx(expected, abs=1e-5)


def test_the_linear_model_is_the_one_lqr_is_designed_on():
    design = controllers.lqr_design(TASK)
    policy = NonlinearMPC(TASK, MPCSettings(horizon=1, hold=1, model="linear", handover=False))
    assert np.array_equal(policy.terminal_cost, design.cost_to_go)
    # The cost-to-go solves the Riccati equation of the design's own model and weights.
    a, b, q, r, p = design.ad, design.bd, design.q, design.r, design.cost_to_go
    riccati = q + a.T @ p @ a - a.T @ p @ b @ np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    assert np.allclose(riccati, p, rtol=1e-9)


def test_with_the_motor_limit_active_it_never_commands_beyond_it_and_keeps_the_tilt_limit():
    policy = NonlinearMPC(TASK)
    rollout = episode(policy, HARD_START)
    torques = rollout.torque[0][np.isfinite(rollout.torque[0])]
    assert policy.stats.solves > 0
    assert np.max(np.abs(torques)) <= TASK.params.max_torque * (1 + 1e-6)
    assert np.mean(np.abs(torques) >= 0.999 * TASK.params.max_torque) > 0.0  # the limit was active
    assert np.nanmax(np.abs(rollout.phi[0])) <= TASK.tilt_limit


def test_it_balances_a_start_lqr_cannot_recover_from():
    lqr = episode(controllers.lqr(TASK), HARD_START)
    assert not lqr.success[0]
    policy = NonlinearMPC(TASK)
    planned = episode(policy, HARD_START)
    assert planned.success[0]
    stats = policy.stats.as_dict()
    assert stats["mpc_fallbacks"] == 0 and 0 < stats["mpc_solves"] < 200  # then LQR takes over (dual mode)
    assert stats["mpc_handovers"] + stats["mpc_solves"] == planned.lengths[0]


def test_inside_lqrs_admissible_set_it_hands_over_and_acts_as_lqr():
    policy, lqr = NonlinearMPC(TASK), controllers.lqr(TASK)
    observations = np.array([[0.0, 0.02, 0.0, 0.0], [0.1, -0.03, 0.05, 0.02]], dtype=np.float32)
    assert np.array_equal(policy(observations), lqr(observations))
    assert policy.stats.handovers == 2 and policy.stats.solves == 0
    design = controllers.lqr_design(TASK)
    rows = handover_rows(design.ad, design.bd, design.gain, TASK, 0.01, 0.1)
    assert np.max(np.abs(rows @ np.array(HARD_START))) > 1.0  # the hard start is outside it


def test_a_late_solve_falls_back_to_lqr_and_is_counted():
    policy = NonlinearMPC(TASK, MPCSettings(horizon=10, deadline=1e-9))
    observation = np.array(HARD_START, dtype=np.float32)
    assert policy(observation)[0] == controllers.lqr(TASK)(observation)[0]
    assert policy.stats.as_dict()["mpc_fallbacks"] == policy.stats.late == policy.stats.solves == 1


def test_a_known_delay_is_predicted_through():
    kwargs = {"action_delay": 3}
    task = SegwayTask.from_kwargs(**kwargs)
    start = (0.0, 0.0, 0.0, -2.0)
    assert not episode(controllers.lqr(task), start, kwargs).success[0]
    assert episode(NonlinearMPC(task), start, kwargs).success[0]


def test_a_lagging_motor_is_in_the_model():
    kwargs = {"motor_time_constant": 0.15}
    task = SegwayTask.from_kwargs(**kwargs)
    policy = NonlinearMPC(task)
    assert policy.size == 5 and np.allclose(policy.gain, controllers.lqr_delay(task).gain)
    starts = evaluation.start_states(kwargs, 8, seed=3)
    assert evaluation.summarize(evaluation.rollout(controllers.lqr(task), kwargs, starts))["success_rate"] < 0.5
    assert evaluation.summarize(evaluation.rollout(policy, kwargs, starts))["success_rate"] == 1.0
    with pytest.raises(ValueError, match="motor_time_constant"):
        NonlinearMPC(SegwayTask.from_kwargs(**env_kwargs("SegwayGoto-v0"), motor_time_constant=0.02))


def test_it_tracks_the_command_of_a_goto_task():
    kwargs = env_kwargs("SegwayGoto-v0")
    rollouts = evaluation.rollout(baselines.baseline("mpc", kwargs), kwargs,
                                  evaluation.start_states(kwargs, 3, seed=5))
    metrics = evaluation.summarize(rollouts)
    assert metrics["success_rate"] == 1.0 and metrics["reached"] == 1.0


def test_on_a_noisy_sensor_it_plans_on_lqgs_estimate():
    kwargs = env_kwargs("SegwayRobust-v0")
    policy = baselines.baseline("mpc", kwargs)
    assert type(policy).__name__ == "FilteredPolicy" and isinstance(policy.policy, NonlinearMPC)
    assert isinstance(baselines.baseline("mpc", {}), NonlinearMPC)  # an exact sensor needs no filter
    measure = evaluation.summarize(evaluation.rollout(policy, kwargs, evaluation.start_states(kwargs, 4, seed=1)))
    assert measure["success_rate"] == 1.0


@pytest.mark.parametrize(("settings", "message"), [
    ({"horizon": 0}, "horizon must be an integer"), ({"hold": 1.5}, "hold must be an integer"),
    ({"tilt_margin": -0.1}, "tilt_margin"), ({"excess_weight": 0}, "excess_weight"),
    ({"handover": "yes"}, "handover must be True or False"), ({"deadline": 0}, "deadline"),
    ({"model": "quadratic"}, "model must be one of nonlinear, linear"), ({"handover_reserve": 1.0}, "handover_reserve"),
])
def test_bad_settings_are_refused_naming_the_setting(settings, message):
    with pytest.raises(ValueError, match=message):
        MPCSettings(**settings)


def test_bad_observations_are_refused():
    policy = NonlinearMPC(TASK, MPCSettings(horizon=5))
    with pytest.raises(ValueError, match="observation must have shape"):
        policy(np.zeros(3))
    goto = NonlinearMPC(SegwayTask.from_kwargs(**env_kwargs("SegwayGoto-v0")), MPCSettings(horizon=5))
    with pytest.raises(ValueError, match="the command"):
        goto(np.zeros(4))


def test_without_casadi_the_baseline_says_which_extra_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)  # import casadi now fails
    with pytest.raises(PolicyError, match=r"segway-gym\[optimal\]"):
        baselines.baseline("mpc", {})


def test_a_batch_plans_each_row_on_its_own():
    policy = NonlinearMPC(TASK, MPCSettings(horizon=10))
    batch = np.array([HARD_START, (0.0, -0.225, 0.0, -2.0)], dtype=np.float32)
    actions = policy(batch)
    assert actions.shape == (2, 1) and actions[0, 0] == pytest.approx(-actions[1, 0], abs=1e-6)  # mirror images
    single = NonlinearMPC(TASK, MPCSettings(horizon=10))(batch[0])
    assert single.shape == (1,) and single[0] == pytest.approx(actions[0, 0], abs=1e-6)


def test_one_sqp_iteration_is_the_gauss_newton_step_of_an_independent_rollout():
    # Away from every constraint a QP step is the unconstrained Gauss-Newton step -(JᵀJ)⁻¹Jᵀr: checked here against
    # the residuals of a rollout by the env's own float physics, differentiated by central differences.
    from segway_gym.sim import physics

    settings = MPCSettings(horizon=8, hold=2, handover=False)
    policy = NonlinearMPC(TASK, settings)
    design = controllers.lqr_design(TASK)
    start, plan = np.array([0.1, 0.04, -0.1, 0.05]), np.full(8, 0.05)
    segway, n = physics.model(TASK.params), settings.horizon
    factor = np.linalg.cholesky(design.cost_to_go).T

    def residual(actions):
        state, states = tuple(start), []
        for action in actions:
            for _ in range(settings.hold):
                state = physics.integrate(state, action * TASK.params.max_torque, TASK.dt, 1, segway)
            states.append(state)
        states = np.array(states)
        stage = np.sqrt(settings.hold * np.diag(design.q)) * states[:-1]
        torque = np.sqrt(settings.hold * design.r[0, 0]) * actions
        return np.concatenate([stage.T.ravel(order="F"), torque, factor @ states[-1]])

    jacobian = np.column_stack([(residual(plan + 1e-6 * e) - residual(plan - 1e-6 * e)) / 2e-6 for e in np.eye(n)])
    expected = plan - np.linalg.solve(jacobian.T @ jacobian, jacobian.T @ residual(plan))
    assert np.all(np.abs(expected) < 0.9) and np.all(np.abs(expected - plan) < settings.trust_radius)
    solved, _ = policy._horizon.step(start, plan[None, :], np.zeros(4))
    assert np.asarray(solved).ravel() == pytest.approx(expected, abs=1e-6)
