"""Recurrent policies (``ppo_lstm``: sb3-contrib's RecurrentPPO): their LSTM state reset at each episode's start
in evaluation, and exported as pure functions with explicit state, equal to ``predict`` in every format."""

import ctypes
import json
import re

import numpy as np
import pytest
import torch

from segway_gym.envs.registration import ROBUST_DEFAULTS
from segway_gym.export import ExportedPolicy, ExportError, Recurrent, load_policy, write
from segway_gym.rl.export import from_sb3
from segway_gym.rl.models import SB3Policy


def recurrent_policy(layers: int = 1, hidden: int = 16, seed: int = 0):
    """An untrained RecurrentPPO policy on SegwayRobust-v0's spaces, its weights drawn wide enough that the
    state matters (the torch default would barely move it)."""
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    venv = SegwaySB3VecEnv(num_envs=1, **ROBUST_DEFAULTS)
    torch.manual_seed(seed)
    policy = RecurrentActorCriticPolicy(venv.observation_space, venv.action_space, lambda _: 0.0,
                                        lstm_hidden_size=hidden, n_lstm_layers=layers, net_arch=[32],
                                        activation_fn=torch.nn.Tanh)
    with torch.no_grad():
        for name, parameter in policy.named_parameters():
            if "lstm_actor" in name:
                parameter.normal_(0.0, 0.5)
    policy.set_training_mode(False)
    return policy


def c_stepper(source, state_size: int):
    """The compiled ``segway_policy_step`` of a recurrent C export, as ``step(obs, state) -> (action, state)``."""
    from tests.conftest import compile_c_library

    lib = compile_c_library(source)
    pointer = ctypes.POINTER(ctypes.c_float)
    lib.segway_policy_step.argtypes, lib.segway_policy_reset.argtypes = [pointer] * 3, [pointer]
    lib.segway_policy_step.restype = lib.segway_policy_reset.restype = None

    def reset(num_envs):
        states = np.ones((num_envs, state_size), dtype=np.float32)
        for row in states:
            lib.segway_policy_reset(row.ctypes.data_as(pointer))
        return states

    def step(obs, state):
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        state = np.array(state, dtype=np.float32)
        actions = np.zeros((len(obs), 1), dtype=np.float32)
        for row, memory, action in zip(obs, state, actions, strict=True):
            lib.segway_policy_step(row.ctypes.data_as(pointer), memory.ctypes.data_as(pointer),
                                   action.ctypes.data_as(pointer))
        return actions, state

    return reset, step


@pytest.mark.parametrize("layers", [1, 2])
def test_every_export_equals_predict_over_whole_episodes(layers, tmp_path):
    """Four envs' episodes of SegwayRobust-v0, one of them restarting part-way: SB3's predict with its LSTM state
    and episode starts, against each export's step with its explicit state (zeros at an episode's start)."""
    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    policy = recurrent_policy(layers)
    exported = from_sb3(policy)
    assert exported.state_size == 2 * 16 * layers
    write(exported, tmp_path / "p.npz")
    write(exported, tmp_path / "p.onnx")
    write(exported, tmp_path / "p.c")
    header = (tmp_path / "p.h").read_text()
    assert f"#define SEGWAY_POLICY_STATE_SIZE {exported.state_size}" in header
    assert "void segway_policy_reset(float *state);" in header
    assert "void segway_policy_step(const float *obs, float *state, float *action);" in header
    code = re.sub(r"/\*.*?\*/", "", (tmp_path / "p.c").read_text(), flags=re.S)  # the comments say what it does
    assert "malloc" not in code and set(re.findall(r"\b([a-z_]+f?)\(", code)) <= {
        "tanhf", "segway_policy_reset", "segway_policy_step"}
    npz, onnx = ExportedPolicy.load(tmp_path / "p.npz"), load_policy(tmp_path / "p.onnx").policy
    c_reset, c_step = c_stepper(tmp_path / "p.c", exported.state_size)
    formats = {"npz": (npz.initial_state, npz.step), "onnx": (onnx.initial_state, onnx.step), "c": (c_reset, c_step)}
    venv = SegwaySB3VecEnv(num_envs=4, seed=3, max_episode_steps=150, **ROBUST_DEFAULTS)
    obs = venv.reset()
    states = {name: reset(4) for name, (reset, _) in formats.items()}
    assert all(not state.any() for state in states.values())
    lstm_state, starts, restarts, moved = None, np.ones(4, dtype=bool), 0, 0.0
    for _ in range(400):
        expected, lstm_state = policy.predict(obs, state=lstm_state, episode_start=starts, deterministic=True)
        for name, (_, step) in formats.items():
            actions, states[name] = step(obs, states[name])
            np.testing.assert_allclose(actions, expected, rtol=0, atol=1e-5, err_msg=name)
        moved = max(moved, float(np.abs(states["npz"]).max()))
        obs, _, done, _ = venv.step(expected)
        for i in np.flatnonzero(done):  # a new episode: its state starts afresh, as RecurrentPPO's does
            for name in formats:
                states[name][i] = 0.0
            restarts += 1
        starts = done
    assert restarts >= 4 and moved > 0.1  # episodes restarted, and the state carried something


def test_the_shells_keep_the_state_per_episode_and_reset_it():
    policy = recurrent_policy()
    exported = from_sb3(policy)
    with pytest.raises(ExportError, match="step"):
        exported(np.zeros((1, 5)))  # a stateful policy cannot act on the observation alone
    shell, sb3 = Recurrent(exported), SB3Policy(policy)
    rng = np.random.default_rng(1)
    episode = rng.normal(size=(30, 3, 5)).astype(np.float32)
    for _ in range(2):  # each batch of episodes starts from the zeros, so it repeats exactly
        shell.reset(3)
        sb3.reset(3)
        first = [shell(obs) for obs in episode]
        np.testing.assert_allclose([sb3(obs) for obs in episode], first, rtol=0, atol=1e-5)
    assert np.ptp(np.array(first)[:, 0, 0]) > 0
    shell.reset(1)
    single = [shell(obs[0]) for obs in episode]  # one env's observations, one action each
    np.testing.assert_allclose(np.array(single), np.array(first)[:, 0], rtol=0, atol=1e-6)


def test_a_crafted_recurrent_file_is_refused_naming_what_is_wrong(tmp_path):
    exported = from_sb3(recurrent_policy())
    arrays = dict(exported.arrays)
    arrays["layer0.weight_hh"] = arrays["layer0.weight_hh"][:, :-1]
    with pytest.raises(ExportError, match="weight_hh"):
        ExportedPolicy(arrays, json.loads(json.dumps(exported.metadata)))
    with pytest.raises(ValueError, match="state must have shape"):
        exported.step(np.zeros((2, 5)), np.zeros((2, 3)))


def test_ppo_lstm_is_named_by_the_zip_itself(tmp_path):
    from sb3_contrib import RecurrentPPO

    from segway_gym.rl.models import zip_algorithm
    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    model = RecurrentPPO("MlpLstmPolicy", SegwaySB3VecEnv(num_envs=2), n_steps=16, batch_size=32, device="cpu")
    model.save(tmp_path / "m.zip")
    assert zip_algorithm(tmp_path / "m.zip") == "ppo_lstm"


@pytest.mark.slow
def test_a_ppo_lstm_run_trains_resumes_exports_and_evaluates_alike_in_every_format(tmp_path):
    from tests.conftest import train_resume_export_evaluate

    out, rows = train_resume_export_evaluate(tmp_path, "--algo", "ppo_lstm", "--env", "SegwayRobust-v0",
                                             "--timesteps", "2048", "--n-envs", "4", "--set", "n_steps:64",
                                             "batch_size:128", "--eval-freq", "1024")
    zip_row = rows["best_model"]
    for name in ("policy.npz", "policy.onnx"):  # one table for the zip and both exports
        for key in ("mean_return", "mean_cost", "success_rate"):
            assert rows[name][key] == pytest.approx(zip_row[key], rel=1e-4), (name, key)
    # Read without pickle, the model acts as SB3's own load of it.
    from sb3_contrib import RecurrentPPO

    from segway_gym.rl.models import load_model

    safe = load_model(out / "best_model.zip", ROBUST_DEFAULTS, env_id="SegwayRobust-v0")
    trusted = SB3Policy(RecurrentPPO.load(out / "best_model.zip", device="cpu"))
    obs = np.random.default_rng(0).normal(size=(50, 2, 5)).astype(np.float32)
    safe.reset(2)
    trusted.reset(2)
    np.testing.assert_array_equal([safe(o) for o in obs], [trusted(o) for o in obs])
