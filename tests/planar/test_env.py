"""Segway-v0 as a Gymnasium environment."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled
from hypothesis import example, given, settings
from hypothesis import strategies as st

import segway_gym
from segway_gym import SegwayEnv, SegwayParams
from segway_gym.sim import physics
from tests.strategies import params as params_strategy


def test_registration_has_a_time_limit_of_1000_steps():
    spec = gym.spec("Segway-v0")
    assert spec.max_episode_steps == 1000
    env = gym.make("Segway-v0")
    assert isinstance(env.unwrapped, SegwayEnv)


def test_make_with_module_prefix_works_without_import():
    code = "import gymnasium as gym; e = gym.make('segway_gym:Segway-v0'); e.reset(seed=0); print(e.spec.id)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "Segway-v0"


def test_spaces_and_read_only_attributes():
    env = SegwayEnv(tilt_limit=0.4, track_limit=2.0)
    assert env.action_space == gym.spaces.Box(-1, 1, (1,), np.float32)
    assert env.observation_space.dtype == np.float32
    big = np.finfo(np.float32).max
    # No state is out of bounds, so every observation, a terminal one included, is inside the space.
    np.testing.assert_array_equal(env.observation_space.high, np.full(4, big, dtype=np.float32))
    assert env.state is None
    obs, _ = env.reset(seed=3)
    assert env.state.dtype == np.float64 and env.state.shape == (4,)
    np.testing.assert_allclose(obs, env.state.astype(np.float32))
    env.state[1] = 99.0  # a copy: the env is untouched
    assert env.state[1] != 99.0
    for name in ("state", "params", "dt"):
        with pytest.raises(AttributeError):
            setattr(env, name, None)
    assert env.dt == 0.01 and env.params == SegwayParams()
    assert env.metadata["render_fps"] == 100
    assert SegwayEnv(dt=0.02).metadata["render_fps"] == 50


def test_step_follows_the_physics_and_reports_torque_and_energy():
    p = SegwayParams()
    env = SegwayEnv(params=p, substeps=2)
    start = [0.1, -0.05, 0.2, 0.3]
    env.reset(options={"state": start})
    obs, reward, terminated, truncated, info = env.step(np.array([0.25], dtype=np.float32))
    expected = physics.integrate(tuple(start), 0.25 * p.max_torque, 0.01, 2, physics.model(p))
    np.testing.assert_array_equal(env.state, expected)
    assert info["torque"] == pytest.approx(0.25 * p.max_torque)
    assert info["energy"] == pytest.approx(physics.mechanical_energy(expected, physics.model(p)))
    terms = ["cost_tilt", "cost_tilt_rate", "cost_position", "cost_velocity", "cost_torque"]
    assert info["cost"] == pytest.approx(sum(info[t] for t in terms))
    w = env.task.weights
    assert info["cost_tilt"] == pytest.approx(w.tilt_weight * expected[1] ** 2)
    assert info["cost_torque"] == pytest.approx(w.torque_weight * 0.25**2)
    assert reward == pytest.approx(w.alive_bonus - info["cost"])
    assert not terminated and not truncated


def test_actions_are_clipped():
    env = SegwayEnv()
    env.reset(options={"state": [0, 0.1, 0, 0]})
    _, _, _, _, info = env.step(np.array([7.0]))
    clipped = env.state
    env.reset(options={"state": [0, 0.1, 0, 0]})
    env.step(np.array([1.0]))
    np.testing.assert_array_equal(env.state, clipped)
    assert info["torque"] == env.params.max_torque
    _, _, _, _, info = env.step(-3.0)  # a bare number is accepted too
    assert info["torque"] == -env.params.max_torque


@pytest.mark.parametrize("bad", [np.array([np.nan]), np.array([np.inf]), [-np.inf], np.zeros(2), "a", [[0.1]] * 2,
                                 "0.5", ["0.5"], True, np.array([True]), None, object()])
def test_bad_actions_raise_and_leave_the_state_alone(bad):
    env = SegwayEnv()
    env.reset(seed=0)
    before = env.state
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    np.testing.assert_array_equal(env.state, before)


def test_step_before_reset_raises():
    with pytest.raises(gym.error.ResetNeeded):
        SegwayEnv().step(np.zeros(1))


@pytest.mark.parametrize(
    "state",
    [[0, 0, 0], [0, 0, 0, 0, 0], [0, np.nan, 0, 0], [np.inf, 0, 0, 0], ["a", 0, 0, 0], None,
     [0, 0.6, 0, 0], [3.5, 0, 0, 0], [0, 0, 1e200, 1e200], [0, 0, 0, 101]],
)
def test_bad_start_states_raise(state):
    env = SegwayEnv()
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": state})


@pytest.mark.parametrize(
    "kwargs, name",
    [({"dt": 0}, "dt"), ({"dt": float("nan")}, "dt"), ({"substeps": 0}, "substeps"), ({"substeps": 1.5}, "substeps"),
     ({"tilt_limit": -1}, "tilt_limit"), ({"track_limit": float("inf")}, "track_limit"),
     ({"reset_noise": -0.1}, "reset_noise"), ({"reset_noise": [0.1, 0.1]}, "reset_noise"),
     ({"reset_noise": float("nan")}, "reset_noise"), ({"tilt_weight": -1}, "tilt_weight"),
     ({"torque_weight": float("nan")}, "torque_weight"), ({"max_cost": 0}, "max_cost"),
     ({"alive_bonus": "x"}, "alive_bonus"), ({"params": {"body_mass": 0}}, "body_mass"),
     ({"params": 3}, "params"), ({"render_mode": "ascii"}, "render_mode"),
     ({"dt": 1e-320}, "dt"), ({"dt": 1e6}, "dt"), ({"dt": "0.01"}, "dt"), ({"tilt_limit": 4}, "tilt_limit"),
     ({"substeps": 10**6}, "substeps"), ({"params": {"max_torque": 1e300}}, "max_torque"),
     ({"params": {"body_mass": 1e-9}}, "body_mass"), ({"params": {"mass": 1}}, "params")],
)
def test_bad_constructor_arguments_raise_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        SegwayEnv(**kwargs)


def test_unknown_keyword_is_a_type_error():
    with pytest.raises(TypeError, match="tilt_wieght"):
        SegwayEnv(tilt_wieght=1.0)


def test_params_accepts_a_dict():
    env = gym.make("Segway-v0", params={"body_mass": 80.0})
    assert env.unwrapped.params.body_mass == 80.0


def test_zero_torque_falls_and_terminates_inside_the_space():
    env = gym.make("Segway-v0")
    obs, _ = env.reset(seed=0)
    steps = 0
    while steps < 1000:
        obs, reward, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        steps += 1
        assert env.observation_space.contains(obs)
        assert 0.0 <= reward <= 1.0
        if terminated:
            break
    assert terminated and not truncated and steps < 200
    assert abs(obs[1]) > env.unwrapped.task.tilt_limit


def test_leaving_the_track_terminates():
    env = SegwayEnv()
    env.reset(options={"state": [2.99, 0.0, 3.0, 0.0]})
    _, _, terminated, _, _ = env.step(np.zeros(1))
    assert terminated


def test_time_limit_truncates():
    env = gym.make("Segway-v0", max_episode_steps=5)
    env.reset(options={"state": [0, 0, 0, 0]})
    for _ in range(5):
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
    assert truncated and not terminated


def test_reset_noise_bounds_the_start():
    env = SegwayEnv(reset_noise=[0.0, 0.2, 0.0, 0.5])
    starts = np.array([env.reset(seed=s)[0] for s in range(200)])
    assert np.all(starts[:, [0, 2]] == 0)
    assert np.abs(starts[:, 1]).max() <= 0.2 and np.abs(starts[:, 3]).max() <= 0.5
    assert np.abs(starts[:, 1]).max() > 0.15


def test_render_rgb_array_draws_the_segway():
    env = gym.make("Segway-v0", render_mode="rgb_array")
    env.reset(options={"state": [0.0, 0.0, 0.0, 0.0]})
    upright = env.render()
    assert upright.shape == (400, 600, 3) and upright.dtype == np.uint8
    assert (upright != 255).any()  # something was drawn on the white background
    env.reset(options={"state": [0.5, 0.3, 0.0, 0.0]})
    env.step(np.array([0.8], dtype=np.float32))
    leaning = env.render()
    assert (leaning != upright).any(axis=2).sum() > 1000
    env.close()


def test_rendering_without_pygame_raises_dependency_not_installed(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)
    env = SegwayEnv(render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match="pip install"):
        env.render()


def test_import_does_not_import_pygame():
    code = ("import sys, segway_gym, gymnasium as gym; gym.make('Segway-v0').reset(seed=0); "
            "print('pygame' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert all(np.isfinite(v) for v in info.values())
        assert env.observation_space.contains(obs), obs
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


actions_strategy = st.lists(
    st.floats(-2.0, 2.0, allow_nan=False, width=32).map(lambda a: np.array([a], dtype=np.float32)),
    min_size=1, max_size=150,
)


@settings(max_examples=40, deadline=None)
@given(params=params_strategy, seed=st.integers(0, 2**31 - 1), actions=actions_strategy,
       dt=st.sampled_from([0.005, 0.01, 0.02]))
# Found by hypothesis (seed 9): a light body and a strong motor reach phi = -1.001 in one step, beyond the
# old bound of 2·tilt_limit, so the terminal observation left the space.
@example(params=SegwayParams(wheel_mass=1, wheel_radius=0.5, wheel_inertia=1, body_mass=1, body_length=0.25,
                             body_inertia=0.03125, gravity=1, max_torque=68),
         seed=0, actions=[np.array([1.0], dtype=np.float32), np.array([0.0], dtype=np.float32)], dt=0.02)
def test_property_finite_inside_the_space_and_reproducible(params, seed, actions, dt):
    env = SegwayEnv(params=params, dt=dt)
    first = rollout(env, seed, actions)
    second = rollout(SegwayEnv(params=params, dt=dt), seed, actions)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])


@settings(max_examples=40, deadline=None)
@given(state=st.tuples(st.floats(-3, 3), st.floats(-0.5, 0.5), st.floats(-5, 5), st.floats(-5, 5)),
       actions=actions_strategy)
def test_property_from_any_valid_start(state, actions):
    env = SegwayEnv()
    env.reset(options={"state": list(state)})
    for action in actions:
        obs, reward, terminated, _, _ = env.step(action)
        assert env.observation_space.contains(obs), obs
        assert 0.0 <= reward <= 1.0
        if terminated:
            break


def test_version():
    assert segway_gym.__version__


def test_a_terminal_observation_beyond_twice_the_limits_is_inside_the_space():
    # The default machine at dt = 0.1 from a valid start reaches phi = 1.354 in one step.
    env = gym.make("Segway-v0", dt=0.1)
    env.reset(options={"state": [0, 0.5, 0, 10]})
    obs, _, terminated, _, _ = env.step(np.zeros(1, dtype=np.float32))
    assert terminated and obs[1] > 1.0 and env.observation_space.contains(obs)


EXTREME = {"params": {"gravity": 1e6, "body_length": 1e-3, "body_inertia": 1e-6}, "dt": 1.0, "tilt_limit": 3.1}
"""A valid but absurd machine and step (an unstable eigenvalue of 7e4 1/s, one 1 s step) that overflow float
arithmetic in the second step."""


def test_a_diverging_simulation_ends_the_episode_alike_in_both_envs():
    """A valid step cannot overflow (from inside the limits, one step of EXTREME grows the state ~1e17-fold),
    but stepping on past the end of an episode can. Both envs step such a state alike: the episode ends,
    the observation stays in the space, the reward is the worst one, and one warning says why. The numpy
    backend gives the single env's numbers; the numba backend's sine is exact only for |phi| < 1.6e6 rad
    (segway_gym.sim.trig), and this state's phi is 1.5e27 rad, so it reaches another non-finite state."""
    from segway_gym import SegwayVectorEnv

    single = SegwayEnv(**EXTREME)
    single.reset(options={"state": [0.0, 0.01, 0.0, 0.0]})
    assert single.step(np.zeros(1, dtype=np.float32))[2]  # terminated, with a huge but finite state
    terminal = single.state
    with pytest.warns(UserWarning, match="diverged"):
        obs, reward, terminated, _, info = single.step(np.zeros(1, dtype=np.float32))
    assert terminated and not np.all(np.isfinite(single.state)) and not np.isfinite(info["energy"])
    assert single.observation_space.contains(obs) and reward == 0.0
    for backend in ("numpy", "numba"):
        batch = SegwayVectorEnv(1, backend=backend, **EXTREME)
        batch.reset(options={"state": [[0.0, 0.01, 0.0, 0.0]]})
        batch._state[:, 0] = terminal  # the same state, without the autoreset a batch would do next
        with pytest.warns(UserWarning, match="diverged"):
            batch_obs, batch_reward, batch_terminated, _, _ = batch.step(np.zeros((1, 1), dtype=np.float32))
        assert batch_terminated[0] and batch.single_observation_space.contains(batch_obs[0])
        assert batch_reward[0] == reward and not np.all(np.isfinite(batch.state[0]))
        if backend == "numpy":
            np.testing.assert_array_equal(batch_obs[0], obs)
            np.testing.assert_array_equal(batch.state[0], single.state)


def states_of(env):
    """Everything an env's next steps depend on, comparable across copies."""
    return env.reset(seed=None)[0] if env.unwrapped._state is None else env.unwrapped.state


# What a new user broke: reset options that were converted or ignored, actions of odd dtypes ---------------------

@pytest.mark.parametrize("state", [["0", "0", "0", "0"], [True, False, False, False], np.zeros(4, dtype=complex),
                                   np.array([0.0, 0.0, 0.0, 0.0], dtype=object)])
def test_a_start_state_must_be_real_numbers_in_both_envs(state):
    from segway_gym import SegwayVectorEnv

    with pytest.raises(ValueError, match=r"options\['state'\] must be real numbers"):
        SegwayEnv().reset(options={"state": state})
    with pytest.raises(ValueError, match=r"options\['state'\] must be real numbers"):
        SegwayVectorEnv(1).reset(options={"state": np.asarray(state)[None]})


def test_an_unknown_reset_option_is_refused_not_ignored():
    from segway_gym import SegwayVectorEnv

    with pytest.raises(ValueError, match="unknown key.*'stat'.*takes 'state'"):
        SegwayEnv().reset(options={"stat": [0, 0, 0, 0]})
    with pytest.raises(ValueError, match="unknown key.*'mask'"):
        SegwayVectorEnv(2).reset(options={"mask": np.ones(2, bool)})
    obs, _ = SegwayEnv().reset(options={"state": [0, 0.1, 0, 0]})  # what is known still works
    assert obs[1] == pytest.approx(0.1)


def test_an_action_of_long_double_gives_plain_floats():
    env = SegwayEnv()
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([0.25], dtype=np.longdouble))
    assert type(reward) is float and type(info["energy"]) is float and type(info["torque"]) is float


@pytest.mark.parametrize("env_id", segway_gym.ENV_IDS)
def test_the_window_is_captioned_with_the_env_it_shows(env_id):
    pygame = pytest.importorskip("pygame")
    env = gym.make(env_id, render_mode="human")  # SDL's dummy video driver: no screen needed
    env.reset(seed=0)
    assert pygame.display.get_caption()[0] == env_id  # it said Segway-v0 whatever the env
    env.close()
