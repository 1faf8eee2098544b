"""SegwayVectorEnv and the SB3 VecEnv over it."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from segway_gym import SegwayEnv, SegwayVectorEnv
from segway_gym.control.planar import controllers


def make(n=4, **kwargs):
    return gym.make_vec("Segway-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def test_make_vec_uses_the_vector_entry_point():
    env = make(8, max_episode_steps=50, tilt_weight=5.0)
    assert isinstance(env, SegwayVectorEnv)
    assert env.max_episode_steps == 50 and env.task.weights.tilt_weight == 5.0
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=0)
    assert obs.shape == (8, 4) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert set(info) == {"cost_tilt", "cost_tilt_rate", "cost_position", "cost_velocity", "cost_torque",
                         "cost", "torque", "energy"}


def test_same_seed_same_batch_and_starts_match_the_single_env_distribution():
    a, b = SegwayVectorEnv(16), SegwayVectorEnv(16)
    np.testing.assert_array_equal(a.reset(seed=7)[0], b.reset(seed=7)[0])
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 16, 1))
    for action in actions:
        out_a, out_b = a.step(action), b.step(action)
        for x, y in zip(out_a[:4], out_b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
    starts = a.reset(seed=1)[0]
    assert np.abs(starts).max() <= 0.1


BACKENDS = ["numpy", "numba"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_env_i_matches_a_single_env_across_an_autoreset(backend):
    n, steps = 6, 140
    vec = SegwayVectorEnv(n, max_episode_steps=60, backend=backend)
    rng = np.random.default_rng(3)
    starts = rng.uniform(-0.1, 0.1, (n, 4))
    actions = rng.uniform(-1.2, 1.2, (steps, n, 1))
    vec.reset(options={"state": starts})
    singles = [SegwayEnv() for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(options={"state": starts[i]})
    pending_reset = np.zeros(n, dtype=bool)
    resets_seen = 0
    for t in range(steps):
        obs, reward, terminated, truncated, info = vec.step(actions[t])
        for i, env in enumerate(singles):
            if pending_reset[i]:
                # NEXT_STEP: this step reset env i; continue the single env from the same new start.
                assert reward[i] == 0 and not terminated[i] and not truncated[i]
                env.reset(options={"state": vec.state[i]})
                resets_seen += 1
                continue
            s_obs, s_reward, s_terminated, _, s_info = env.step(actions[t, i])
            np.testing.assert_allclose(vec.state[i], env.state, rtol=0, atol=1e-12)
            assert reward[i] == pytest.approx(s_reward, abs=1e-12)
            assert terminated[i] == s_terminated
            for key, value in s_info.items():
                assert info[key][i] == pytest.approx(value, abs=1e-9), key
        pending_reset = terminated | truncated
    assert resets_seen >= n  # every env went through at least one autoreset


def test_numba_and_numpy_backends_give_the_same_rollouts():
    n = 300
    rng = np.random.default_rng(11)
    actions = rng.uniform(-1.5, 1.5, (200, n, 1))
    envs = [SegwayVectorEnv(n, max_episode_steps=80, backend=b, substeps=2) for b in BACKENDS]
    outputs = [env.reset(seed=5) for env in envs]
    np.testing.assert_array_equal(outputs[0][0], outputs[1][0])
    for action in actions:
        (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = (env.step(action) for env in envs)
        np.testing.assert_allclose(envs[0].state, envs[1].state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_array_equal(tr1, tr2)
        for key in i1:
            np.testing.assert_allclose(i1[key], i2[key], rtol=1e-12, atol=1e-9, err_msg=key)


@pytest.mark.parametrize("max_episode_steps", [1, 3])
def test_the_backends_count_steps_alike_through_short_episodes_and_partial_resets(max_episode_steps):
    """The numba kernel counts the steps, truncates and marks the autoresets itself; numpy does it in Python."""
    n = 300
    rng = np.random.default_rng(3)
    envs = [SegwayVectorEnv(n, max_episode_steps=max_episode_steps, backend=b) for b in BACKENDS]
    for env in envs:
        env.reset(seed=2)
    truncations = 0
    for t in range(12):
        action = rng.uniform(-1, 1, (n, 1))
        (_, r1, te1, tr1, _), (_, r2, te2, tr2, _) = (env.step(action) for env in envs)
        np.testing.assert_array_equal(tr1, tr2)
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(envs[0]._steps, envs[1]._steps)
        truncations += tr1.sum()
        assert (envs[0]._steps <= max_episode_steps).all()
        if t == 5:
            mask = rng.random(n) < 0.3
            for env in envs:
                env.reset(options={"reset_mask": mask})
            np.testing.assert_array_equal(envs[0]._steps, envs[1]._steps)
    assert truncations > 0


def test_backend_choice():
    assert SegwayVectorEnv(8).backend == "numpy"  # auto: too few envs to pay for numba's import
    assert SegwayVectorEnv(256).backend == "numba"
    assert SegwayVectorEnv(256, backend="numpy").backend == "numpy"
    with pytest.raises(ValueError, match="backend"):
        SegwayVectorEnv(4, backend="cuda")


def test_truncation_is_per_env():
    vec = SegwayVectorEnv(3, max_episode_steps=10)
    vec.reset(options={"state": np.zeros((3, 4))})
    policy = controllers.lqr(vec.task)
    obs = vec.state.astype(np.float32)
    for _ in range(10):
        obs, _, terminated, truncated, _ = vec.step(policy(obs))
    assert truncated.all() and not terminated.any()


def test_reset_mask_resets_only_those_envs():
    vec = SegwayVectorEnv(4)
    vec.reset(seed=0)
    for _ in range(5):
        vec.step(np.full((4, 1), 0.3))
    before = vec.state
    obs, _ = vec.reset(options={"reset_mask": np.array([True, False, True, False])})
    np.testing.assert_array_equal(obs[[1, 3]], before[[1, 3]].astype(np.float32))
    assert np.abs(obs[[0, 2]]).max() <= 0.1


@pytest.mark.parametrize("bad", [np.zeros((3, 1)), np.zeros((4, 2)), np.array([[0.0], [np.nan], [0.0], [0.0]]),
                                 np.array([0.0, 0.0, np.inf, 0.0]), "x", ["0.5"] * 4, np.ones((4, 1), dtype=bool),
                                 [True, False, True, False], None])
@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_actions_raise_and_change_no_env(bad, backend):
    vec = SegwayVectorEnv(4, backend=backend)
    vec.reset(seed=0)
    before = vec.state
    with pytest.raises(ValueError, match="actions"):
        vec.step(bad)
    np.testing.assert_array_equal(vec.state, before)


@pytest.mark.parametrize("state", [np.zeros((3, 4)), np.zeros(4), np.full((4, 4), np.nan)])
def test_bad_start_states_raise(state):
    with pytest.raises(ValueError, match="state"):
        SegwayVectorEnv(4).reset(options={"state": state})


@pytest.mark.parametrize("kwargs, name", [({"num_envs": 0}, "num_envs"),
                                          ({"max_episode_steps": 0}, "max_episode_steps"),
                                          ({"dt": -1}, "dt"), ({"render_mode": "human"}, "render_mode")])
def test_bad_arguments_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        SegwayVectorEnv(**kwargs)


def test_render_returns_one_frame_or_a_grid():
    one = SegwayVectorEnv(1, render_mode="rgb_array")
    one.reset(seed=0)
    assert one.render().shape == (400, 600, 3)
    many = SegwayVectorEnv(5, render_mode="rgb_array")
    many.reset(seed=0)
    grid = many.render()
    assert grid.shape == (2 * 200, 3 * 300, 3) and grid.dtype == np.uint8


# SB3 ------------------------------------------------------------------------------------------

def test_sb3_vecenv_semantics():
    from stable_baselines3.common.vec_env import VecEnv

    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    venv = SegwaySB3VecEnv(num_envs=4, seed=0, max_episode_steps=20)
    assert isinstance(venv, VecEnv)
    first = venv.reset()
    again = SegwaySB3VecEnv(num_envs=4, seed=0).reset()
    np.testing.assert_array_equal(first, again)
    saw_done = False
    for _ in range(25):
        obs, reward, done, infos = venv.step(np.zeros((4, 1), dtype=np.float32))
        assert obs.shape == (4, 4) and reward.shape == (4,) and done.shape == (4,)
        for i in np.flatnonzero(done):
            saw_done = True
            assert "terminal_observation" in infos[i]
            assert not np.array_equal(infos[i]["terminal_observation"], obs[i])  # obs is the new start
            assert np.abs(obs[i]).max() <= 0.1
    assert saw_done
    assert venv.get_attr("dt") == [0.01] * 4
    assert venv.env_method("render") == [None] * 4
    venv.seed(3)
    np.testing.assert_array_equal(venv.reset(), SegwaySB3VecEnv(num_envs=4, seed=3).reset())


def test_sb3_vecenv_under_vecnormalize_and_vecmonitor_trains_ppo():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    venv = VecNormalize(VecMonitor(SegwaySB3VecEnv(num_envs=8, seed=0)))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0)
    model.learn(1024)
    assert model.num_timesteps >= 1024
    assert len(model.ep_info_buffer) > 0  # VecMonitor saw finished episodes


def test_tiny_soak_keeps_rss_flat():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("soak", Path(__file__).parents[2] / "bench" / "soak_vector.py")
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    readings = soak.soak(env_steps=400 * 256, num_envs=256, samples=8)
    assert max(readings[2:]) - readings[2] < 2.0  # MiB, after warm-up allocations


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kwargs", [{}, {"render_mode": "rgb_array"}, {"param_ranges": {"body_mass": [80, 120]},
                                                                        "push_rate": 2.0, "obs_noise": 0.01}])
def test_the_batch_pickles_and_deep_copies_in_every_state(backend, kwargs):
    import copy
    import pickle

    env = SegwayVectorEnv(4, max_episode_steps=30, backend=backend, **kwargs)
    copy.deepcopy(env)  # before any reset
    env.reset(seed=2)
    for _ in range(5):
        env.step(np.full((4, 1), 0.3))
    if env.render_mode:
        env.render()
    actions = np.random.default_rng(0).uniform(-1, 1, (60, 4, 1))
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        twin = pickle.loads(pickle.dumps(env))  # the original goes on from the same point each time
        for action in actions:
            for a, b in zip(twin.step(action)[:4], clone.step(action)[:4], strict=True):
                np.testing.assert_array_equal(a, b)
        if env.render_mode:
            np.testing.assert_array_equal(twin.render(), clone.render())


def test_sb3_vecenv_over_the_robust_batch_reports_new_machines_and_trains():
    from stable_baselines3 import PPO

    from segway_gym import ROBUST_DEFAULTS
    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    venv = SegwaySB3VecEnv(num_envs=4, seed=0, max_episode_steps=15, **ROBUST_DEFAULTS)
    assert venv.observation_space.shape == (5,)
    venv.reset()
    ended = 0
    for _ in range(40):
        obs, _, done, infos = venv.step(np.zeros((4, 1), dtype=np.float32))
        for i in np.flatnonzero(done):
            ended += 1
            machine = infos[i]["params"]  # the new episode's machine, for the env that reset
            assert 85 <= machine["body_mass"] <= 155
            assert machine["body_mass"] == venv.venv.machines["body_mass"][i]
    assert ended >= 8
    PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu").learn(256)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_huge_valid_action_is_clipped_without_a_warning(backend):
    env = SegwayVectorEnv(num_envs=3, backend=backend)
    env.reset(seed=0)
    env.step(np.full((3, 1), 1e308))  # the finiteness check once summed the actions: an overflow warning
    np.testing.assert_array_equal(env._torque, np.full(3, env.task.params.max_torque))
    with pytest.raises(ValueError, match="envs \\[1\\] got NaN or inf"):
        env.step(np.array([[0.0], [np.inf], [0.0]]))
