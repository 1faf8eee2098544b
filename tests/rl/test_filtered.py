"""Agents behind a Kalman filter (``observation_filter: kalman``): the policy acts on the filter's estimate of the
state instead of the raw readings; training and evaluation filter alike, each condition gets its own filter, and
the exports carry the filter as state, equal to the policy over whole episodes."""

import copy
import json
import pickle
import re

import numpy as np
import pytest

from segway_gym.control.planar import controllers, evaluation
from segway_gym.control.planar.estimation import FilteredPolicy, KalmanReadings, SteadyStateKalman, kalman_design
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.planar.vector import SegwayVectorEnv
from segway_gym.envs.registration import ROBUST_DEFAULTS
from segway_gym.errors import ExportError

# The suite's "robust, sensor 30x" sensor on the robust machines: what the filtered agents train on.
NOISY_KWARGS = {**ROBUST_DEFAULTS, "obs_noise": [0.0, 0.09, 0.6, 0.6], "tilt_bias": 0.2,
                "position_resolution": 0.045}
DESIGN_KWARGS = {k: v for k, v in NOISY_KWARGS.items() if k != "param_ranges"}


def test_a_batch_filter_restarts_one_env_alone():
    design = kalman_design(SegwayTask.from_kwargs(**DESIGN_KWARGS))
    readings = np.random.default_rng(0).normal(0.0, 0.1, (40, 3, 4))
    commands = np.random.default_rng(1).uniform(-0.5, 0.5, (40, 3))
    batch = SteadyStateKalman(design)
    batch.reset(3)
    singles = [SteadyStateKalman(design) for _ in range(3)]
    for t in range(40):
        if t == 25:  # env 1 starts a new episode: only its filter starts anew
            batch.restart(np.array([False, True, False]))
            singles[1].reset(1)
        estimate = batch.update(readings[t]).copy()
        for k, single in enumerate(singles):
            np.testing.assert_allclose(estimate[k], single.update(readings[t, k][None])[0], rtol=0, atol=1e-12)
            single.predict(commands[t, k][None])
        batch.predict(commands[t])


def run_behind_filter(kwargs: dict, steps: int = 400, episodes: int = 16, seed: int = 4):
    """(true states, raw readings, what the policy behind the filter saw) along LQR's episodes behind the filter."""
    seen, gain = [], controllers.lqr(SegwayTask.from_kwargs(**DESIGN_KWARGS))

    def recording_lqr(obs):
        seen.append(np.array(obs[:, :4], dtype=np.float64))
        return gain(obs)

    policy = FilteredPolicy(recording_lqr, kwargs)
    env = SegwayVectorEnv(num_envs=episodes, **NOISY_KWARGS)
    obs, _ = env.reset(seed=seed)
    policy.reset(episodes)
    truth, raw = [], []
    for _ in range(steps):
        truth.append(env.state.copy())
        raw.append(obs[:, :4].astype(np.float64))
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        assert not (terminated | truncated).any()
    return np.array(truth), np.array(raw), np.array(seen)


def test_the_policy_sees_the_estimate_not_the_noise_nor_the_bias():
    truth, raw, seen = run_behind_filter(DESIGN_KWARGS)
    settled = slice(100, None)  # past the first second, where the bias is not yet told from the tilt
    reading_error = np.sqrt(np.mean((raw - truth)[settled] ** 2, axis=(0, 1)))
    estimate_error = np.sqrt(np.mean((seen - truth)[settled] ** 2, axis=(0, 1)))
    # tilt (its noise and the 0.2 rad bias), tilt rate and speed: the estimate is several times nearer the truth
    assert np.all(estimate_error[1:] < 0.4 * reading_error[1:]), (estimate_error, reading_error)
    assert abs(np.mean((seen - truth)[settled, :, 1])) < 0.1 * abs(np.mean((raw - truth)[settled, :, 1]))


def test_training_and_evaluation_filter_alike_across_episode_ends():
    """The training VecEnv's filtered observations (terminal ones included) are what a KalmanReadings fed the
    raw readings of the same episodes gives, restarted where an episode ends; the evaluation's FilteredPolicy is
    that KalmanReadings in front of the network."""
    from segway_gym.rl.sb3 import KalmanObservation, SegwaySB3VecEnv

    raw = SegwaySB3VecEnv(num_envs=4, seed=2, max_episode_steps=40, **NOISY_KWARGS)
    filtered = KalmanObservation(SegwaySB3VecEnv(num_envs=4, seed=2, max_episode_steps=40, **NOISY_KWARGS),
                                 NOISY_KWARGS)
    reference = KalmanReadings(SegwayTask.from_kwargs(**DESIGN_KWARGS))
    reference.reset(4)
    gain = controllers.lqr()
    raw_obs, obs = raw.reset(), filtered.reset()
    np.testing.assert_array_equal(obs, reference.observe(raw_obs))
    ends = 0
    for _ in range(100):
        actions = gain(obs)
        reference.act(actions)
        raw_obs, _, done, raw_infos = raw.step(actions)
        obs, _, filtered_done, infos = filtered.step(actions)
        np.testing.assert_array_equal(done, filtered_done)
        if done.any():
            last = raw_obs.copy()
            for i in np.flatnonzero(done):
                last[i] = raw_infos[i]["terminal_observation"]
            ended = reference.observe(last)
            for i in np.flatnonzero(done):
                np.testing.assert_array_equal(infos[i]["terminal_observation"], ended[i])
                ends += 1
            reference.restart(done)
            np.testing.assert_array_equal(obs, reference.observe(raw_obs, rows=done))
        else:
            np.testing.assert_array_equal(obs, reference.observe(raw_obs))
        assert not np.array_equal(obs[:, :4], raw_obs[:, :4])
    assert ends >= 8


def test_each_condition_gets_its_own_filter_and_the_same_network():
    network = controllers.lqr()
    policy = FilteredPolicy(network, DESIGN_KWARGS)
    light = policy.for_task(ROBUST_DEFAULTS)
    assert light.policy is network and light is not policy
    heavy_noise = np.diag(policy.readings.filter.design.reading_covariance)
    light_noise = np.diag(light.readings.filter.design.reading_covariance)
    assert np.all(light_noise[1:] < heavy_noise[1:] / 100)  # 30 x the noise: 900 x the variance
    designed = []

    class Spy(FilteredPolicy):
        def for_task(self, env_kwargs):
            designed.append(env_kwargs)
            return super().for_task(env_kwargs)

    starts = evaluation.start_states(NOISY_KWARGS, 4, seed=0)
    evaluation.rollout(Spy(network, {}), NOISY_KWARGS, starts, max_steps=20)
    assert designed == [DESIGN_KWARGS]  # the condition's sensor, motor and delay; not its machines


def test_a_filtered_policy_pickles_and_deep_copies_mid_episode():
    policy = FilteredPolicy(controllers.lqr(), DESIGN_KWARGS)
    observations = np.random.default_rng(5).normal(0.0, 0.05, (20, 3, 5)).astype(np.float32)
    policy.reset(3)
    for obs in observations[:10]:
        policy(obs)
    copies = [copy.deepcopy(policy), pickle.loads(pickle.dumps(policy))]
    expected = [policy(obs) for obs in observations[10:]]
    for other in copies:
        np.testing.assert_array_equal([other(obs) for obs in observations[10:]], expected)
    with pytest.raises(ValueError, match="observation must have shape"):
        policy(np.zeros(3))


def test_a_residual_of_zeros_is_lqg_and_any_other_is_added_to_lqgs_action():
    """``lqg_residual``: behind the same filter, the action is lqg's plus the scaled network action; a network of
    zeros acts as lqg itself over whole episodes, with the motor's lag and delay of the robust machine."""
    from segway_gym.control.planar.estimation import lqg

    kwargs = {**DESIGN_KWARGS, "action_delay": 2}
    zeros = FilteredPolicy(controllers.ZeroPolicy(), kwargs, residual_scale=0.5)
    classical = lqg(SegwayTask.from_kwargs(**kwargs))
    env = SegwayVectorEnv(num_envs=6, **{**NOISY_KWARGS, "action_delay": 2})
    obs, _ = env.reset(seed=1)
    zeros.reset(6)
    for _ in range(300):
        action = zeros(obs)
        np.testing.assert_allclose(action, classical(obs), rtol=0, atol=1e-6)
        obs, _, terminated, truncated, _ = env.step(action)
        assert not (terminated | truncated).any()

    def constant(obs):
        return np.full((len(obs), 1), 0.8, np.float32)  # 0.8 x 0.5: 0.4 on top of lqg's, clipped to [-1, 1]

    pushed = FilteredPolicy(constant, kwargs, residual_scale=0.5)
    reference = FilteredPolicy(controllers.ZeroPolicy(), kwargs, residual_scale=0.5)
    obs, _ = env.reset(seed=2)
    pushed.reset(6)
    reference.reset(6)
    compared = 0
    for _ in range(20):
        base = reference(obs)
        action = pushed(obs)
        inside = np.abs(base) < 1.0  # where lqg's own action is not clipped (the sum takes it unclipped)
        np.testing.assert_allclose(action[inside], np.clip(base + 0.4, -1, 1)[inside], rtol=0, atol=1e-6)
        compared += int(inside.sum())
        reference.readings.filter.estimate = pushed.readings.filter.estimate.copy()  # follow what was applied
        reference.readings.in_flight.values = pushed.readings.in_flight.values.copy()
        obs, *_ = env.step(action)
    assert compared > 60
    assert pushed.for_task(ROBUST_DEFAULTS).residual_scale == 0.5
    with pytest.raises(ValueError, match=r"lqg_residual must be a number in \(0, 2\]"):
        FilteredPolicy(controllers.ZeroPolicy(), kwargs, residual_scale=3.0)


def test_a_residual_training_env_gives_each_env_lqgs_action_plus_the_residual():
    """The training VecEnv of an ``lqg_residual`` run: each env is given what KalmanReadings.command makes of the
    agent's residual, across episode ends, and the agent sees the filtered readings as without a residual."""
    from segway_gym.rl.sb3 import KalmanObservation, SegwaySB3VecEnv

    class Recorder(SegwaySB3VecEnv):
        def step_async(self, actions):
            self.applied = np.array(actions)
            super().step_async(actions)

    inner = Recorder(num_envs=3, seed=5, max_episode_steps=30, **NOISY_KWARGS)
    venv = KalmanObservation(inner, NOISY_KWARGS, residual_scale=0.25)
    raw = SegwaySB3VecEnv(num_envs=3, seed=5, max_episode_steps=30, **NOISY_KWARGS)
    reference = KalmanReadings(SegwayTask.from_kwargs(**DESIGN_KWARGS), residual_scale=0.25)
    reference.reset(3)
    obs, raw_obs = venv.reset(), raw.reset()
    np.testing.assert_array_equal(obs, reference.observe(raw_obs))
    rng, ends = np.random.default_rng(0), 0
    for _ in range(70):
        residuals = rng.uniform(-1.0, 1.0, (3, 1)).astype(np.float32)
        applied = reference.command(residuals).astype(np.float32)[:, None]
        reference.act(applied)
        obs, _, done, _ = venv.step(residuals)
        raw_obs, _, raw_done, _ = raw.step(applied)
        np.testing.assert_array_equal(inner.applied, applied)
        np.testing.assert_array_equal(done, raw_done)
        if done.any():
            reference.restart(done)
            ends += int(done.sum())
        np.testing.assert_array_equal(obs, reference.observe(raw_obs, rows=done if done.any() else None))
    assert ends >= 6


def filtered_network(seed: int = 0, residual_scale: float | None = None):
    """An untrained PPO policy on SegwayRobust-v0's spaces, behind the filter of the noisy sensor (and a residual on
    lqg's action with ``residual_scale``)."""
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    from segway_gym.rl.models import SB3Policy
    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    venv = SegwaySB3VecEnv(num_envs=1, **ROBUST_DEFAULTS)
    torch.manual_seed(seed)
    network = ActorCriticPolicy(venv.observation_space, venv.action_space, lambda _: 0.0, net_arch=[32, 32],
                                activation_fn=torch.nn.Tanh)
    network.set_training_mode(False)
    if residual_scale is not None:  # an untrained net acts near 0: scale its output layer up to matter beside lqg
        with torch.no_grad():
            network.action_net.weight.mul_(30.0)
    return network, FilteredPolicy(SB3Policy(network), DESIGN_KWARGS, residual_scale=residual_scale)


@pytest.mark.parametrize("residual_scale", [None, 0.5])
def test_every_export_carries_the_filter_and_equals_the_policy_over_whole_episodes(tmp_path, residual_scale):
    from segway_gym.control.planar.estimation import lqg
    from segway_gym.export import ExportedPolicy, load_policy, write
    from segway_gym.rl.export import from_sb3
    from segway_gym.rl.sb3 import SegwaySB3VecEnv
    from tests.rl.test_recurrent import c_stepper

    network, policy = filtered_network(residual_scale=residual_scale)
    exported = from_sb3(network, observation_filter=policy.exported_filter(), env_id="SegwayRobust-v0",
                        env_kwargs=NOISY_KWARGS)
    size = policy.readings.filter.design.size
    assert exported.state_size == size + 1 + 1  # the estimate, the one action in flight, the begun flag
    for suffix in (".npz", ".onnx", ".c"):
        write(exported, tmp_path / f"p{suffix}")
    header = (tmp_path / "p.h").read_text()
    assert f"#define SEGWAY_POLICY_STATE_SIZE {exported.state_size}" in header and "Kalman filter" in header
    code = re.sub(r"/\*.*?\*/", "", (tmp_path / "p.c").read_text(), flags=re.S)
    assert "malloc" not in code and set(re.findall(r"\b([a-z_]+f?)\(", code)) <= {
        "tanhf", "segway_policy_reset", "segway_policy_step"}
    npz, onnx = ExportedPolicy.load(tmp_path / "p.npz"), load_policy(tmp_path / "p.onnx").policy
    assert npz.metadata["observation_filter"]["action_delay"] == 1
    c_reset, c_step = c_stepper(tmp_path / "p.c", exported.state_size)
    formats = {"npz": (npz.initial_state, npz.step), "onnx": (onnx.initial_state, onnx.step), "c": (c_reset, c_step)}
    venv = SegwaySB3VecEnv(num_envs=4, seed=3, max_episode_steps=150, **NOISY_KWARGS)
    obs = venv.reset()
    policy.reset(4)
    states = {name: reset(4) for name, (reset, _) in formats.items()}
    restarts, classical, apart = 0, lqg(SegwayTask.from_kwargs(**DESIGN_KWARGS)), []
    classical.reset(4)
    for _ in range(400):
        if residual_scale is not None:  # lqg on the same readings, to see that the residual does act
            classical.filter.estimate = policy.readings.filter.estimate.copy()
            classical._in_flight.values = policy.readings.in_flight.values.copy()
            classical._first = policy.readings.filter._first
        expected = policy(obs)
        for name, (_, step) in formats.items():
            actions, states[name] = step(obs, states[name])
            np.testing.assert_allclose(actions, expected, rtol=0, atol=1e-5, err_msg=name)
        if residual_scale is not None:
            apart.append(np.abs(expected - classical(obs)).max())
        obs, _, done, _ = venv.step(expected)
        for i in np.flatnonzero(done):  # a new episode: the filter's state starts afresh (zeros)
            for name in formats:
                states[name][i] = 0.0
            restarts += 1
        policy.readings.restart(done)
    assert restarts >= 4
    if residual_scale is not None:
        assert npz.residual[1] == residual_scale and np.median(apart) > 0.01
    # Without its filter the network alone acts on the raw readings, and differently.
    assert not np.allclose(npz.network()(obs), policy(obs), atol=1e-3)


def test_an_exported_filter_loads_back_behind_a_filter_designed_per_condition(tmp_path):
    from segway_gym import policies
    from segway_gym.rl.export import from_sb3

    network, policy = filtered_network()
    from_sb3(network, observation_filter=policy.exported_filter(), env_id="SegwayRobust-v0",
             env_kwargs=NOISY_KWARGS).save(tmp_path / "p.npz")
    resolved = policies.resolve([str(tmp_path / "p.npz")]).policies["p"]
    assert isinstance(resolved, FilteredPolicy) and resolved.readings.filter.design.size == 6  # and the motor
    obs = np.random.default_rng(0).normal(0.0, 0.05, (30, 2, 5)).astype(np.float32)
    resolved.reset(2)
    policy.reset(2)
    np.testing.assert_allclose([resolved(o) for o in obs], [policy(o) for o in obs], rtol=0, atol=1e-5)


@pytest.mark.parametrize(("change", "message"), [
    (lambda arrays, meta: arrays.update({"filter.gain": np.zeros((5, 3))}), "filter.gain must have shape"),
    (lambda arrays, meta: arrays.pop("filter.start_gain"), "filter.start_gain is missing"),
    (lambda arrays, meta: meta["observation_filter"].update(action_delay=-1), "action_delay"),
    (lambda arrays, meta: meta.update(observation_filter="kalman"), "mapping of kind 'kalman'"),
    (lambda arrays, meta: meta.pop("observation_filter"), "mapping of kind 'kalman'")])
def test_a_crafted_filter_is_refused(change, message):
    from segway_gym.export import ExportedPolicy
    from segway_gym.rl.export import from_sb3

    network, policy = filtered_network()
    good = from_sb3(network, observation_filter=policy.exported_filter())
    arrays, meta = dict(good.arrays), copy.deepcopy(good.metadata)
    change(arrays, meta)
    with pytest.raises(ExportError, match=message):
        ExportedPolicy(arrays, meta)


@pytest.mark.slow  # a command, end to end
@pytest.mark.parametrize(("env_id", "args", "message"), [
    ("SegwayRobust-v0", ["--set", "observation_filter:ekf"], "observation_filter must be one of kalman"),
    ("SegwayPath-v0", ["--set", "observation_filter:kalman"], "planar tasks' sensors"),
    ("SegwayRobust-v0", ["--set", "observation_filter:kalman", "--set", "frame_stack:4"], "stack one or the other"),
    ("SegwayRobust-v0", ["--set", "observation_filter:kalman", "--set", "curriculum:{tilt_bias: 0.2}"],
     "which a curriculum changes"),
    ("SegwayRobust-v0", ["--set", "lqg_residual:0.5"], "lqg_residual needs observation_filter: kalman"),
    ("SegwayRobust-v0", ["--set", "observation_filter:kalman", "--set", "lqg_residual:3"],
     "lqg_residual must be a number in (0, 2]")])
def test_what_a_filter_cannot_have_is_refused_in_one_line(env_id, args, message, tmp_path):
    from tests.conftest import train_refuses_in_one_line

    train_refuses_in_one_line(tmp_path, message, "--algo", "ppo", "--env", env_id, *args)


@pytest.mark.slow
@pytest.mark.parametrize("residual", [[], ["lqg_residual:0.5"]], ids=["filtered", "residual"])
def test_a_filtered_run_trains_resumes_exports_and_evaluates_behind_its_filter(tmp_path, residual):
    from tests.conftest import train_resume_export_evaluate

    out, rows = train_resume_export_evaluate(tmp_path, "--algo", "ppo", "--env", "SegwayRobust-v0", "--set",
                                             "observation_filter:kalman", *residual, "n_steps:64", "batch_size:128",
                                             "--n-envs", "4", "--timesteps", "2048", "--eval-freq", "1024")
    # x, phi, x_dot, phi_dot, the lagging torque, the bias; one action in flight; the begun flag
    assert "SEGWAY_POLICY_STATE_SIZE 8" in (tmp_path / "policy.h").read_text()
    for name in ("policy.npz", "policy.onnx"):
        assert rows[name]["mean_return"] == pytest.approx(rows["best_model"]["mean_return"], rel=1e-4)
    from segway_gym.rl.models import load_model

    loaded = load_model(out / "best_model.zip", ROBUST_DEFAULTS, env_id="SegwayRobust-v0")
    assert isinstance(loaded, FilteredPolicy) and loaded.residual_scale == (0.5 if residual else None)
    exported = json.loads(str(np.load(tmp_path / "policy.npz")["metadata"]))["observation_filter"]
    assert exported.get("residual_scale") == (0.5 if residual else None)


def test_the_filtered_config_is_the_asymmetric_config_behind_the_filter_on_the_task_weights():
    """serial/filtered/ppo.yml (which trained the shipped agent) is the asymmetric one behind the filter; the
    packaged filtered/ppo.yml is that with the parallel trainer's batch, and nothing else changed."""
    import yaml

    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR, SCRIPT_SECTION

    asymmetric = yaml.safe_load((HYPERPARAMS_DIR / "asymmetric" / "ppo.yml").read_text())
    serial = yaml.safe_load((HYPERPARAMS_DIR / "serial" / "filtered" / "ppo.yml").read_text())
    entry, base = serial["SegwayRobust-v0"], asymmetric["SegwayRobust-v0"]
    assert {key for key in entry.keys() | base.keys() if entry.get(key) != base.get(key)} == {"env_wrapper"}
    assert entry["env_wrapper"] == [{"segway_gym.envs.wrappers.ShapedReward": {"alive_bonus": 2.0}},
                                    base["env_wrapper"][1]]
    own, base_own = serial[SCRIPT_SECTION]["SegwayRobust-v0"], asymmetric[SCRIPT_SECTION]["SegwayRobust-v0"]
    assert own == {**base_own, "observation_filter": "kalman"}
    parallel = yaml.safe_load((HYPERPARAMS_DIR / "filtered" / "ppo.yml").read_text())
    changed, was = parallel["SegwayRobust-v0"], serial["SegwayRobust-v0"]
    assert {key for key in changed.keys() | was.keys() if changed.get(key) != was.get(key)} == {
        "n_timesteps", "n_envs", "n_steps", "batch_size", "policy_kwargs"}
    from segway_gym.rl.hyperparams import parse_python_dict

    faster = parse_python_dict(changed["policy_kwargs"], "policy_kwargs")
    assert faster.pop("optimizer_kwargs") == {"eps": 1e-5, "fused": True}  # SB3's Adam, in one kernel
    assert faster == parse_python_dict(was["policy_kwargs"], "policy_kwargs")
    # Evaluations every 500k steps (each leaves a checkpoint to resume from), the periodic ones every 1M.
    assert parallel[SCRIPT_SECTION]["SegwayRobust-v0"] == {**own, "eval_freq": 500000, "checkpoint_freq": 1000000}


def test_the_residual_config_is_the_filtered_config_with_the_residual_on_the_robust_default():
    import yaml

    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR, SCRIPT_SECTION

    filtered = yaml.safe_load((HYPERPARAMS_DIR / "filtered" / "ppo.yml").read_text())
    residual = yaml.safe_load((HYPERPARAMS_DIR / "residual" / "ppo.yml").read_text())
    assert residual["SegwayRobust-v0"] == filtered["SegwayRobust-v0"]
    own, base = residual[SCRIPT_SECTION]["SegwayRobust-v0"], filtered[SCRIPT_SECTION]["SegwayRobust-v0"]
    assert own == {**{k: v for k, v in base.items() if k != "train_env_kwargs"}, "lqg_residual": 0.5}
