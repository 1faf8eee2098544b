"""The parallel trainer: BatchPPO's rollout and buffer against SB3's own, and the lean SB3 adapter over the batch."""

import re

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from segway_gym import ROBUST_DEFAULTS
from segway_gym.envs.registration import env_kwargs
from segway_gym.rl.parallel import BatchPPO, BatchRolloutBuffer
from segway_gym.rl.sb3 import SegwaySB3VecEnv

SMALL = {"n_steps": 24, "batch_size": 96, "n_epochs": 1, "seed": 3, "device": "cpu"}


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def test_the_adapter_builds_infos_only_for_the_envs_that_ended():
    venv = SegwaySB3VecEnv(num_envs=6, seed=0, max_episode_steps=5, **ROBUST_DEFAULTS)
    venv.reset()
    ended = 0
    for _ in range(12):
        obs, _, done, infos = venv.step(np.full((6, 1), 0.1, dtype=np.float32))
        assert len(infos) == 6 and len({id(info) for info in infos}) == 6  # no dict shared between envs
        for i, info in enumerate(infos):
            if not done[i]:
                assert info == {}
                continue
            ended += 1
            assert info["TimeLimit.truncated"] is True  # 5 steps: the time limit, not a fall
            assert info["terminal_observation"].shape == (5,) and not np.array_equal(info["terminal_observation"],
                                                                                       obs[i])
            # its last step's info, as floats, and the new episode's machine
            assert info["cost"] == pytest.approx(float(venv.last_info["cost"][i]))
            assert info["torque"] == float(venv.last_info["torque"][i])
            assert info["params"]["body_mass"] == venv.venv.machines["body_mass"][i]
        assert set(venv.last_info) >= {"cost", "torque", "energy"} and venv.last_info["cost"].shape == (6,)
    assert ended == 12  # every env ended at steps 5 and 10


def fields(buffer):
    names = ("observations", "actions", "rewards", "episode_starts", "values", "log_probs", "advantages", "returns")
    if isinstance(buffer, BatchRolloutBuffer):
        return {name: np.asarray(getattr(buffer, name)) if name in ("values", "returns")
                else getattr(buffer, name).cpu().numpy() for name in names}
    return {name: getattr(buffer, name) for name in names}


@pytest.mark.parametrize("env_id", ["Segway-v0", "SegwayRobust-v0", "SegwayPath-v0"])
def test_batch_ppo_collects_the_rollout_sb3s_ppo_collects(env_id):
    """Same seed, same policy draws: every field of the rollout, the timed-out envs' bootstrap γ·V(s_T) in the
    rewards and the GAE advantages included, equals SB3's to float32 rounding."""

    def collected(cls):
        venv = VecMonitor(SegwaySB3VecEnv(num_envs=8, seed=3, env_id=env_id, max_episode_steps=10,
                                          **env_kwargs(env_id)))
        model = cls("MlpPolicy", venv, **SMALL)
        _, callback = model._setup_learn(SMALL["n_steps"] * 8)
        assert model.collect_rollouts(venv, callback, model.rollout_buffer, SMALL["n_steps"])
        return model

    ours, theirs = collected(BatchPPO), collected(PPO)
    assert isinstance(ours.rollout_buffer, BatchRolloutBuffer) and type(theirs.rollout_buffer) is RolloutBuffer
    a, b = fields(ours.rollout_buffer), fields(theirs.rollout_buffer)
    assert b["episode_starts"].sum() >= 8  # timeouts happened, so the bootstrap was tested
    for name in a:
        np.testing.assert_allclose(a[name], b[name], rtol=1e-5, atol=1e-5, err_msg=name)
    assert len(ours.ep_info_buffer) == len(theirs.ep_info_buffer) > 0
    assert [e["r"] for e in ours.ep_info_buffer] == [e["r"] for e in theirs.ep_info_buffer]


def test_the_buffers_advantages_are_sb3s_on_the_same_transitions():
    from gymnasium import spaces

    rng = np.random.default_rng(0)
    space, action = spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (2,), np.float32)
    ours = BatchRolloutBuffer(7, space, action, "cpu", gae_lambda=0.9, gamma=0.97, n_envs=5)
    theirs = RolloutBuffer(7, space, action, "cpu", gae_lambda=0.9, gamma=0.97, n_envs=5)
    for _ in range(7):
        step = (rng.normal(size=(5, 3)).astype(np.float32), rng.normal(size=(5, 2)).astype(np.float32),
                rng.normal(size=5).astype(np.float32), rng.random(5) < 0.3,
                torch.as_tensor(rng.normal(size=(5, 1)), dtype=torch.float32),
                torch.as_tensor(rng.normal(size=5), dtype=torch.float32))
        ours.add(*step)
        theirs.add(*step)
    last, dones = torch.as_tensor(rng.normal(size=(5, 1)), dtype=torch.float32), rng.random(5) < 0.5
    ours.compute_returns_and_advantage(last, dones)
    theirs.compute_returns_and_advantage(last, dones)
    np.testing.assert_allclose(ours.advantages.numpy(), theirs.advantages, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ours.returns, theirs.returns, rtol=1e-6, atol=1e-6)
    # A minibatch generator that covers every transition once, in some order, as the tensors it holds.
    batches = list(ours.get(10))
    assert [len(b.observations) for b in batches] == [10, 10, 10, 5]
    seen = np.concatenate([b.returns.numpy() for b in batches])
    np.testing.assert_allclose(np.sort(seen), np.sort(theirs.returns.ravel()), rtol=1e-6)


def test_one_update_on_the_whole_rollout_is_sb3s():
    """With one minibatch of the whole rollout, the order of the transitions does not matter: the update is
    SB3's PPO's to float rounding."""
    models = []
    for cls in (BatchPPO, PPO):
        venv = SegwaySB3VecEnv(num_envs=8, seed=3, max_episode_steps=10)
        model = cls("MlpPolicy", venv, n_steps=16, batch_size=128, n_epochs=2, seed=3, device="cpu")
        model.learn(128)
        models.append(model)
    for (name, ours), theirs in zip(models[0].policy.state_dict().items(), models[1].policy.state_dict().values(),
                                    strict=True):
        np.testing.assert_allclose(ours.numpy(), theirs.numpy(), rtol=1e-4, atol=1e-5, err_msg=name)


def test_a_batch_ppo_zip_is_a_ppo_zip_and_back(tmp_path):
    venv = VecNormalize(SegwaySB3VecEnv(num_envs=4, seed=0))
    model = BatchPPO("MlpPolicy", venv, n_steps=16, batch_size=64, seed=0, device="cpu")
    model.learn(64)
    model.save(tmp_path / "batch.zip")
    import json
    import zipfile

    data = json.loads(zipfile.ZipFile(tmp_path / "batch.zip").read("data"))
    assert data["rollout_buffer_class"] is None  # nothing of segway-gym's is stored in the zip
    plain = PPO.load(tmp_path / "batch.zip", device="cpu")
    assert type(plain.rollout_buffer) is RolloutBuffer
    obs = np.random.default_rng(0).normal(size=(20, 4)).astype(np.float32)
    np.testing.assert_array_equal(plain.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    again = BatchPPO.load(tmp_path / "batch.zip", env=venv, device="cpu")
    assert isinstance(again.rollout_buffer, BatchRolloutBuffer)
    again.learn(64, reset_num_timesteps=False)
    assert again.num_timesteps == 128


def test_the_rollout_lives_on_the_models_device():
    model = BatchPPO("MlpPolicy", SegwaySB3VecEnv(num_envs=4, seed=0), n_steps=8, batch_size=32, device="cpu")
    model.learn(32)
    buffer = model.rollout_buffer
    assert all(tensor.device == model.device for tensor in (buffer.observations, buffer.actions, buffer.advantages,
                                                            buffer.return_tensor))
    assert all(batch.observations.device == model.device for batch in buffer.get(8))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a GPU")
def test_on_a_gpu_the_policy_and_the_rollout_are_there():
    model = BatchPPO("MlpPolicy", SegwaySB3VecEnv(num_envs=64, seed=0), n_steps=8, batch_size=256, device="cuda")
    model.learn(1024)
    assert model.rollout_buffer.observations.is_cuda and next(model.policy.parameters()).is_cuda


def test_the_buffer_refuses_what_it_cannot_hold():
    from gymnasium import spaces

    with pytest.raises(ValueError, match="Box observations and actions"):
        BatchRolloutBuffer(4, spaces.Discrete(3), spaces.Box(-1, 1, (1,)), "cpu")


@pytest.mark.parametrize("device, message", [
    ("meta", "a run trains on cpu or cuda (or auto), not meta"),
    ("mps", "a run trains on cpu or cuda (or auto), not mps"),
    ("xla", "a run trains on cpu or cuda (or auto), not xla"),
    ("cuda:99", "torch sees"),
])
def test_a_device_that_cannot_train_here_is_a_one_line_refusal(device, message):
    from segway_gym.errors import ConfigError
    from segway_gym.rl.config import check_device

    with pytest.raises(ConfigError, match=re.escape(message)) as raised:
        check_device(device)
    assert "\n" not in str(raised.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="a machine with a GPU trains on it")
def test_cuda_without_a_gpu_is_refused_rather_than_trained_on_the_cpu(tmp_path):
    from conftest import run_script

    out = tmp_path / "run"
    result = run_script("train.py", "--algo", "ppo", "--timesteps", "512", "--device", "cuda", "--out", out,
                        "--no-progress")
    assert result.returncode == 2 and "--device 'cuda': torch sees no GPU" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["Segway-v0", "SegwayPath-v0"])
def test_the_packaged_parallel_run_trains_resumes_after_kill_9_and_exports_equal_to_predict(env_id, tmp_path):
    """The packaged configuration (its thousands of envs, large minibatches) through everything a run does:
    killed by SIGKILL after its first evaluation, resumed to the end with nothing lost, then scored and exported
    (.npz, .onnx, .c), each export equal to SB3's predict on the model's own observations."""
    import signal
    import time

    from conftest import run_script, start_script

    from segway_gym.export import load_policy
    from segway_gym.rl.folder import RunFolder
    from segway_gym.rl.hyperparams import load_hyperparams
    from tests.rl.test_export import compile_c

    hp = load_hyperparams("ppo", env_id)
    rollout = hp["n_envs"] * hp["n_steps"]
    assert hp["n_envs"] >= 64 and hp["batch_size"] >= 512  # what makes it the parallel trainer's
    out = tmp_path / "run"
    # Two rollouts: killed after the first one's evaluation, resumed through the second (SegwayPath-v0's rollout
    # is 65,536 steps: four of them made this the suite's longest test, 108 s, for no further check).
    args = ["--algo", "ppo", "--env", env_id, "--timesteps", str(2 * rollout), "--eval-freq", str(rollout),
            "--eval-episodes", "3", "--no-progress", "--out", str(out)]
    process = start_script("train.py", *args)
    deadline = time.time() + 240
    while len(RunFolder(out).evaluations()) < 1 and process.poll() is None:
        assert time.time() < deadline, "no evaluation in time"
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.communicate()
    before = RunFolder(out).evaluations()
    resumed = run_script("train.py", "--resume", str(out), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    after = RunFolder(out).evaluations()
    steps = [int(float(row["timesteps"])) for row in after]
    assert steps == sorted(set(steps)) and steps[-1] >= 2 * rollout
    assert all(row["timesteps"] in {r["timesteps"] for r in after + RunFolder(out).evaluations(
        "evaluations_abandoned.csv")} for row in before)
    scored = run_script("evaluate.py", str(out / "best_model.zip"), "lqr", "--episodes", "3", "--no-plots")
    assert scored.returncode == 0, scored.stderr
    model = PPO.load(out / "best_model.zip", device="cpu")
    observations = np.random.default_rng(0).normal(size=(300, model.observation_space.shape[0])).astype(np.float32)
    expected = model.predict(observations * 0.3, deterministic=True)[0]
    for suffix in (".npz", ".onnx", ".c"):
        exported = run_script("export.py", str(out / "best_model.zip"), "--out", str(tmp_path / f"policy{suffix}"))
        assert exported.returncode == 0, exported.stderr
        policy = (compile_c(tmp_path / "policy.c", actions=expected.shape[1]) if suffix == ".c"
                  else load_policy(tmp_path / f"policy{suffix}"))
        np.testing.assert_allclose(policy(observations * 0.3), expected, rtol=0, atol=1e-5, err_msg=suffix)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_a_policy_acts_through_its_arrays_as_predict_does(algo):
    """SB3Policy's fast path (the actor as arrays, what each training evaluation and evaluate.py run): equal to
    SB3's predict and clip, with VecNormalize's statistics, to float32 rounding; ten times cheaper a call."""
    from stable_baselines3 import SAC, TD3

    from segway_gym.rl.models import SB3Policy

    venv = VecNormalize(SegwaySB3VecEnv(num_envs=4, seed=0), norm_reward=False)
    cls = {"ppo": BatchPPO, "sac": SAC, "td3": TD3}[algo]
    kwargs = {"n_steps": 32, "batch_size": 64} if algo == "ppo" else {"learning_starts": 50}
    model = cls("MlpPolicy", venv, seed=0, device="cpu", **kwargs)
    model.learn(256)
    policy = SB3Policy(model, venv)
    assert policy._actor is not None
    raw = np.random.default_rng(0).normal(scale=0.3, size=(500, 4)).astype(np.float32)
    expected = np.clip(model.predict(venv.normalize_obs(raw), deterministic=True)[0], -1, 1)
    np.testing.assert_allclose(policy(raw), expected, rtol=0, atol=1e-5)
    np.testing.assert_allclose(policy(raw[0]), expected[0], rtol=0, atol=1e-5)  # one observation alone
