"""The two-wheeled robustness suite: its grid, what each cell hands the envs and the baselines, the command."""

import json

import numpy as np
import pytest
from conftest import run_script

from segway_gym.control.two_wheel import suite as two_wheel_suite
from segway_gym.control.two_wheel.suite import run_two_wheel_suite, two_wheel_conditions
from segway_gym.envs.registration import TWO_WHEEL_DEFAULTS, TWO_WHEEL_ROBUST_DEFAULTS


def test_the_grid_has_four_levels_of_each_disturbance_and_the_robust_default():
    grid = two_wheel_conditions()
    disturbances = [c.disturbance for c in grid]
    assert disturbances[0] == "nominal" and disturbances[-1] == "robust default"
    for name in ("body mass", "tyre mismatch", "sensor noise", "motor lag", "delay", "push"):
        assert disturbances.count(name) == 4
    assert len({c.key for c in grid}) == len(grid)
    mismatch = [c.env_kwargs["params"]["wheel_radius_difference"] for c in grid if c.disturbance == "tyre mismatch"]
    assert mismatch == [0.002, 0.004, 0.008, 0.016]
    robust = grid[-1].env_kwargs
    assert "observe_actions" not in robust and robust["param_ranges"] == TWO_WHEEL_ROBUST_DEFAULTS["param_ranges"]


def test_each_cell_reaches_the_env_and_the_baselines_are_designed_without_the_machine(monkeypatch):
    designed = []
    original = two_wheel_suite.two_wheel_baseline

    def spy(name, kwargs):
        designed.append(kwargs)
        return original(name, kwargs)

    monkeypatch.setattr(two_wheel_suite, "two_wheel_baseline", spy)
    cells = [c for c in two_wheel_conditions() if c.label in ("nominal", "tyre mismatch 16 mm", "delay 8 steps")]

    class Recorder:
        """A learned policy stands in: it is used as it is, and sees the observation it was made for."""

        def __init__(self):
            self.sizes = []

        def __call__(self, obs):
            self.sizes.append(obs.shape[1])
            return np.zeros((obs.shape[0], 2), dtype=np.float32)

    recorder = Recorder()
    base = {**TWO_WHEEL_DEFAULTS["SegwayPath-v0"], "observe_actions": 1, "push_rate": 3.0}
    result = run_two_wheel_suite({"lqr": "lqr", "agent": recorder}, episodes=4, seed=2, env_kwargs=base,
                                 conditions=cells)
    assert [d.get("params") for d in designed] == [None, None, None]  # the machine is not the baseline's to know
    assert designed[2]["action_delay"] == 8 and "push_rate" not in designed[0]  # the base's disturbances go
    assert set(recorder.sizes) == {4 + 2 + 8 + 2}  # sensors, path errors, lookahead, the action observed
    nominal, mismatched = (result["results"][label]["agent"] for label in ("nominal", "tyre mismatch 16 mm"))
    assert nominal["mean_cost"] != mismatched["mean_cost"]  # the same torques on other tyres: another motion
    assert result["results"]["nominal"]["lqr"]["success_rate"] == 1.0


@pytest.mark.slow
def test_evaluate_runs_the_suite_on_a_two_wheeled_env(tmp_path):
    out = tmp_path / "suite"
    result = run_script("evaluate.py", "lqr", "zero", "--env", "SegwayPath-v0", "--suite", "robust", "--episodes",
                        "3", "--out", str(out), "--no-plots")
    assert result.returncode == 0, result.stderr
    assert "| tyre mismatch 16 mm |" in result.stdout
    suite = json.loads((out / "robust.json").read_text())
    assert len(suite["conditions"]) == len(two_wheel_conditions())
    assert suite["results"]["robust default"]["lqr"]["success_rate"] == 1.0
    assert suite["results"]["nominal"]["zero"]["success_rate"] == 0.0
