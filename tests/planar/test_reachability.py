"""The region of attraction's references: the linear estimate, the planner, the env's check, the shipped limit."""

import json

import numpy as np
import pytest
from conftest import run_script

from segway_gym.control.planar import controllers, evaluation, reachability
from segway_gym.envs.planar.env import SegwayEnv
from segway_gym.envs.planar.task import SegwayTask

TASK = SegwayTask()
TILTS, RATES = evaluation.roa_axes(TASK)  # evaluate.py's default map


@pytest.fixture(scope="module")
def planner():
    return reachability.RecoveryPlanner(TASK)


def test_the_linear_estimate_is_the_unstable_modes_reach():
    bound = reachability.linear_bound(TASK, TILTS, RATES)
    assert bound.shape == (41, 41) and bound[20, 20]
    assert round(bound.mean(), 3) == 0.988  # 98.8% of the default map, as found when the question was asked
    assert (bound == bound[::-1, ::-1]).all()  # the machine is mirror-symmetric
    # Leaning one way and falling that way fast is outside; leaning one way and swinging back is inside.
    assert not reachability.linear_bound(TASK, np.array([0.5]), np.array([2.5]))[0, 0]
    assert reachability.linear_bound(TASK, np.array([0.5]), np.array([-2.5]))[0, 0]


@pytest.mark.slow
def test_a_start_lqr_balances_is_planned_and_confirmed(planner):
    start = (0.0, 0.3, 0.0, 0.0)
    assert evaluation.region_of_attraction(controllers.lqr(TASK), {}, np.array([0.3]), np.array([0.0]))[0, 0]
    plan = planner.plan(start)
    assert plan.feasible and plan.torques.shape == (planner.steps,) and plan.states.shape == (planner.steps + 1, 4)
    assert np.all(np.abs(plan.torques) <= TASK.params.max_torque)
    assert reachability.certify(TASK, np.array([start]), [plan]).tolist() == [True]


@pytest.mark.slow
def test_the_planner_recovers_a_start_where_lqr_falls(planner):
    start = (0.0, 0.1, 0.0, 2.5)  # saturated LQR holds full torque, then falls backwards at 0.52 s
    assert not evaluation.region_of_attraction(controllers.lqr(TASK), {}, np.array([0.1]), np.array([2.5]))[0, 0]
    plan = planner.plan(start)
    assert plan.feasible
    assert reachability.certify(TASK, np.array([start]), [plan]).tolist() == [True]


@pytest.mark.slow
def test_a_start_that_no_torque_can_save_gets_no_plan(planner):
    start = (0.0, TASK.tilt_limit, 0.0, 2.5)  # on the tilt limit and falling out of it
    for action in (-1.0, 1.0):  # the first step leaves the limit whatever the torque
        env = SegwayEnv()
        env.reset(seed=0, options={"state": start})
        assert env.step(np.array([action], dtype=np.float32))[2]
    assert not planner.plan(start).feasible


@pytest.mark.slow
def test_the_tracker_checks_its_batch_and_balances_after_the_plan(planner):
    plan = planner.plan((0.0, 0.2, 0.0, 0.0))
    tracker = reachability.PlanTracker(TASK, [plan, plan])
    with pytest.raises(ValueError, match="holds 2 plans, not 3"):
        tracker.reset(3)
    tracker.reset(2)
    obs = np.zeros((2, 4), dtype=np.float32)
    for _ in range(planner.steps * planner.hold):
        tracker(obs)
    assert np.array_equal(tracker(obs), np.zeros((2, 1)))  # after the plan, LQR: zero at the upright


def test_a_bad_horizon_is_refused():
    with pytest.raises(ValueError, match="horizon must be at least"):
        reachability.RecoveryPlanner(TASK, horizon=0.001)
    with pytest.raises(ValueError, match="perfect machine"):
        reachability.recovery_limit(SegwayTask.from_kwargs(obs_noise=0.01), TILTS[:2], RATES[:2])


@pytest.mark.slow
def test_a_tiny_grid_end_to_end(planner):
    tilts, rates = np.array([-0.45, 0.0, 0.45]), np.array([-2.5, 0.0, 2.5])
    limit = reachability.recovery_limit(TASK, tilts, rates, planner)
    assert limit.recoverable[1, 1] and not limit.recoverable[2, 2] and not limit.recoverable[0, 0]
    assert (limit.recoverable == limit.recoverable[::-1, ::-1]).all()
    assert (limit.recoverable <= (limit.planned | limit.by_lqr)).all()
    assert limit.by_lqr[1, 1] and np.isnan(limit.excess[1, 1]) == (not limit.checked[1, 1])


@pytest.fixture(scope="module")
def shipped():
    limit = reachability.packaged_limit(TASK, TILTS, RATES)
    assert limit is not None, "the shipped limit is missing or was computed for another task or grid"
    return limit


@pytest.mark.slow
def test_the_shipped_limit_agrees_with_what_is_known(shipped):
    lqr = evaluation.region_of_attraction(controllers.lqr(TASK), {}, TILTS, RATES)
    assert np.array_equal(shipped.by_lqr, lqr)  # the env still balances what it did when the limit was computed
    assert shipped.fraction > lqr.mean() and (shipped.recoverable >= lqr).all()
    # Known answers: from every start LQR balances next to the edge of its region, the planner found a plan.
    assert shipped.checked.sum() > 50 and shipped.agreement == 1.0
    assert (shipped.recoverable == shipped.recoverable[::-1, ::-1]).all()  # each half was checked on its own
    assert (shipped.recoverable <= (shipped.planned | lqr)).all()
    # The tilt limit and the track only take starts away from what the linearised machine could recover.
    assert not (shipped.recoverable & ~reachability.linear_bound(TASK, TILTS, RATES)).any()
    assert reachability.packaged_limit(SegwayTask.from_kwargs(track_limit=2.0), TILTS, RATES) is None
    assert reachability.packaged_limit(TASK, TILTS[::2], RATES[::2]) is None


@pytest.mark.slow  # a command, end to end
def test_evaluate_reports_the_fractions(tmp_path, shipped):
    out = tmp_path / "eval"
    result = run_script("evaluate.py", "lqr", "zero", "--episodes", "5", "--out", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads((out / "results.json").read_text())
    assert data["roa"]["limit_fraction"] == pytest.approx(shipped.fraction)
    assert data["roa"]["linear_bound_fraction"] == pytest.approx(0.988, abs=5e-4)
    assert data["policies"]["zero"]["roa_fraction"] < data["policies"]["lqr"]["roa_fraction"] < shipped.fraction
    assert data["policies"]["lqr"]["roa_fraction_of_limit"] == pytest.approx(
        data["policies"]["lqr"]["roa_fraction"] / shipped.fraction)
    other = run_script("evaluate.py", "lqr", "--episodes", "5", "--out", str(tmp_path / "other"), "--roa-grid", "11")
    assert other.returncode == 0, other.stderr
    assert json.loads((tmp_path / "other" / "results.json").read_text())["roa"]["limit_fraction"] is None
