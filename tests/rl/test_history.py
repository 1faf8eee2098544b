"""Policies with a history of their readings (``frame_stack``): stacked as SB3's VecFrameStack stacks them, in
training, evaluation, export and every export format."""

import json

import numpy as np
import pytest

from segway_gym.envs.registration import ROBUST_DEFAULTS
from segway_gym.export import ExportError, FrameStacked, load_policy
from segway_gym.export.history import StackedObservations


def test_the_history_is_vecframestack_s_through_autoresets():
    from stable_baselines3.common.vec_env import VecFrameStack

    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    venv = VecFrameStack(SegwaySB3VecEnv(num_envs=5, seed=0, max_episode_steps=30, **ROBUST_DEFAULTS), 4)
    size = venv.observation_space.shape[0] // 4
    history = StackedObservations(4, size)
    stacked = venv.reset()
    np.testing.assert_array_equal(history.push(stacked[:, -size:]), stacked)
    rng = np.random.default_rng(0)
    restarts = 0
    for _ in range(80):
        stacked, _, done, _ = venv.step(rng.uniform(-1, 1, (5, 1)).astype(np.float32))
        for i in np.flatnonzero(done):  # the env restarted: a new history, as VecFrameStack starts one
            history.reset_env(i)
            restarts += 1
        np.testing.assert_array_equal(history.push(stacked[:, -size:]), stacked)
    assert restarts >= 5


def test_the_shell_acts_on_single_and_batched_observations_and_refuses_what_cannot_stack():
    class Sum:
        observation_size = 6

        def __call__(self, obs):
            return obs.sum(axis=1, keepdims=True)

    shell = FrameStacked(Sum(), 3)
    assert shell.observation_size == 2
    shell.reset(1)
    assert shell(np.array([1.0, 1.0, 99.0])).tolist() == [2.0]  # only the leading columns are read
    assert shell(np.array([2.0, 2.0])).tolist() == [6.0]
    shell.reset(2)
    assert shell(np.ones((2, 2))).tolist() == [[2.0], [2.0]]
    with pytest.raises(ExportError, match="cannot stack 4"):
        FrameStacked(Sum(), 4)


@pytest.mark.slow
def test_a_frame_stacked_run_trains_resumes_exports_and_evaluates_alike_in_every_format(tmp_path):
    from tests.conftest import run_script
    from tests.rl.test_export import compile_c

    run = tmp_path / "run"
    first = run_script("train.py", "--algo", "ppo", "--env", "SegwayRobust-v0", "--set", "frame_stack:3",
                       "--timesteps", 2048, "--n-envs", 4, "--eval-freq", 1024, "--eval-episodes", 4, "--out", run)
    assert first.returncode == 0, first.stderr
    resumed = run_script("train.py", "--resume", run, "--timesteps", 4096)
    assert resumed.returncode == 0, resumed.stderr
    for suffix in (".npz", ".onnx", ".c"):
        exported = run_script("export.py", run / "best_model.zip", "--out", tmp_path / f"policy{suffix}")
        assert exported.returncode == 0, exported.stderr
    assert "#define SEGWAY_POLICY_FRAME_STACK 3" in (tmp_path / "policy.h").read_text()
    table = run_script("evaluate.py", run / "best_model.zip", tmp_path / "policy.npz", tmp_path / "policy.onnx",
                       "--episodes", 6, "--no-plots", "--out", tmp_path / "eval")
    assert table.returncode == 0, table.stderr
    rows = json.loads((tmp_path / "eval" / "results.json").read_text())["policies"]
    zip_row, npz_row, onnx_row = (rows[name] for name in ("best_model", "policy.npz", "policy.onnx"))
    for key in ("mean_return", "mean_cost", "success_rate"):
        assert npz_row[key] == pytest.approx(zip_row[key], rel=1e-4)
        assert onnx_row[key] == pytest.approx(zip_row[key], rel=1e-4)
    # The exports are functions of the stacked input: the C one, too, equals the numpy one on it.
    npz = load_policy(tmp_path / "policy.npz")
    assert isinstance(npz, FrameStacked) and npz.n_stack == 3 and npz.observation_size == 5
    stacked = np.random.default_rng(1).normal(size=(500, 15)).astype(np.float32) * 0.2
    np.testing.assert_allclose(compile_c(tmp_path / "policy.c")(stacked), npz.policy(stacked), rtol=0, atol=1e-5)
