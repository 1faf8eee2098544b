"""The asymmetric critic: in training the critic also reads the true state the batched env appends, the actor only
the sensors; evaluation, export and the loader see the sensors alone."""


import numpy as np
import pytest
import torch
import yaml

from segway_gym.envs.registration import ROBUST_DEFAULTS, TWO_WHEEL_DEFAULTS
from segway_gym.rl.asymmetric import AsymmetricActorCriticPolicy, AsymmetricMirrorActorCriticPolicy
from segway_gym.rl.export import from_sb3
from segway_gym.rl.models import SB3Policy
from segway_gym.rl.sb3 import SegwaySB3VecEnv


@pytest.mark.parametrize(("env_id", "kwargs", "sensors", "state"), [
    ("SegwayRobust-v0", ROBUST_DEFAULTS, 5, 4),
    ("SegwayPathRobust-v0", TWO_WHEEL_DEFAULTS["SegwayPathRobust-v0"], 16, 7)])
def test_the_training_env_appends_the_true_state_terminal_observations_included(env_id, kwargs, sensors, state):
    plain = SegwaySB3VecEnv(num_envs=6, seed=2, env_id=env_id, max_episode_steps=40, **kwargs)
    venv = SegwaySB3VecEnv(num_envs=6, seed=2, env_id=env_id, observe_state=True, max_episode_steps=40, **kwargs)
    assert venv.observation_space.shape == (sensors + state,)
    obs, plain_obs = venv.reset(), plain.reset()
    np.testing.assert_array_equal(obs[:, :sensors], plain_obs)  # the same episodes, the sensors as they were
    np.testing.assert_allclose(obs[:, sensors:], venv.venv.state, rtol=1e-6)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(60):
        actions = rng.uniform(-0.3, 0.3, (6, venv.action_space.shape[0])).astype(np.float32)
        obs, _, done, infos = venv.step(actions)
        plain_obs, *_ = plain.step(actions)
        np.testing.assert_array_equal(obs[:, :sensors], plain_obs)
        np.testing.assert_allclose(obs[:, sensors:], venv.venv.state, rtol=1e-6, atol=1e-6)  # the new starts too
        for i in np.flatnonzero(done):
            terminal = infos[i]["terminal_observation"]
            assert terminal.shape == (sensors + state,) and not np.allclose(terminal[sensors:], obs[i, sensors:])
            ends += 1
        assert all(row in venv.observation_space for row in obs)
    assert ends >= 6


def test_the_actor_reads_the_sensors_and_the_critic_the_state_too():
    venv = SegwaySB3VecEnv(num_envs=1, observe_state=True, **ROBUST_DEFAULTS)
    torch.manual_seed(0)
    for cls in (AsymmetricActorCriticPolicy, AsymmetricMirrorActorCriticPolicy):
        policy = cls(venv.observation_space, venv.action_space, lambda _: 1e-3, actor_observation_size=5,
                     net_arch=[16, 16], activation_fn=torch.nn.Tanh)
        obs = torch.randn(8, 9)
        other = obs.clone()
        other[:, 5:] = torch.randn(8, 4)  # another true state behind the same readings
        with torch.no_grad():
            same_actions = policy.get_distribution(obs).distribution.mean
            np.testing.assert_array_equal(same_actions, policy.get_distribution(other).distribution.mean)
            assert not torch.allclose(policy.predict_values(obs), policy.predict_values(other))
        exported = from_sb3(policy)
        assert exported.observation_size == 5  # the export's inputs are the sensors alone
        np.testing.assert_allclose(exported(obs[:, :5].numpy()), np.clip(same_actions.numpy(), -1, 1), atol=1e-6)
        assert np.abs(SB3Policy(policy)(obs[:, :5].numpy()) - exported(obs[:, :5].numpy())).max() < 1e-6
    with pytest.raises(ValueError, match="actor_observation_size"):
        AsymmetricActorCriticPolicy(venv.observation_space, venv.action_space, lambda _: 1e-3,
                                    actor_observation_size=10)


def test_the_asymmetric_config_is_the_history_config_without_the_history():
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR, SCRIPT_SECTION

    history = yaml.safe_load((HYPERPARAMS_DIR / "history" / "ppo.yml").read_text())
    asymmetric = yaml.safe_load((HYPERPARAMS_DIR / "asymmetric" / "ppo.yml").read_text())
    entry, base = asymmetric["SegwayRobust-v0"], history["SegwayRobust-v0"]
    differ = {key for key in entry.keys() | base.keys() if entry.get(key) != base.get(key)}
    assert differ == {"frame_stack", "policy"}
    assert entry["policy"] == "segway_gym.rl.asymmetric.AsymmetricMirrorActorCriticPolicy"
    assert asymmetric[SCRIPT_SECTION] == history[SCRIPT_SECTION]


@pytest.mark.slow  # a command, end to end
@pytest.mark.parametrize(("args", "message"), [
    (["--vec-env", "dummy"], "only --vec-env batched"),
    (["--set", "frame_stack:2"], "does not take frame_stack")])
def test_what_an_asymmetric_critic_cannot_have_is_refused_in_one_line(args, message, tmp_path):
    from tests.conftest import train_refuses_in_one_line

    train_refuses_in_one_line(tmp_path, message, "--algo", "ppo", "--env", "SegwayRobust-v0", "--set",
                              "policy:AsymmetricMlpPolicy", *args)


@pytest.mark.slow
def test_an_asymmetric_run_trains_resumes_exports_and_evaluates_on_the_sensors(tmp_path):
    from tests.conftest import train_resume_export_evaluate

    out, rows = train_resume_export_evaluate(tmp_path, "--algo", "ppo", "--env", "SegwayRobust-v0", "--set",
                                             "policy:AsymmetricMlpPolicy", "n_steps:64", "batch_size:128",
                                             "--n-envs", "4", "--timesteps", "2048", "--eval-freq", "1024")
    assert "#define SEGWAY_POLICY_OBS_SIZE 5" in (tmp_path / "policy.h").read_text()
    for name in ("policy.npz", "policy.onnx"):
        assert rows[name]["mean_return"] == pytest.approx(rows["best_model"]["mean_return"], rel=1e-4)
    # Read without pickle, the model acts as SB3's own load of it, whatever the state columns hold.
    from stable_baselines3 import PPO

    from segway_gym.rl.models import load_model

    safe = load_model(out / "best_model.zip", ROBUST_DEFAULTS, env_id="SegwayRobust-v0")
    model = PPO.load(out / "best_model.zip", device="cpu")
    assert model.observation_space.shape == (9,) and model.policy.actor_observation_size == 5
    sensors = np.random.default_rng(0).normal(size=(50, 5)).astype(np.float32)
    full = np.concatenate([sensors, np.random.default_rng(1).normal(size=(50, 4)).astype(np.float32)], axis=1)
    # (its actor runs as arrays, SB3Policy's fast path: equal to predict to float32 rounding, as every export is)
    np.testing.assert_allclose(safe(sensors), np.clip(model.predict(full, deterministic=True)[0], -1, 1),
                               rtol=0, atol=1e-5)
