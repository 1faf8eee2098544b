"""The disturbance models in both envs: each against hand-computed cases, seeding, equality, validation."""

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import step_backends_alike

from segway_gym import ROBUST_DEFAULTS, SegwayEnv, SegwayParams, SegwayVectorEnv
from segway_gym.control.planar.controllers import lqr
from segway_gym.envs.planar import task as task_module
from segway_gym.sim import physics

EVERYTHING = {**ROBUST_DEFAULTS, "push_rate": 3.0, "obs_noise": [0.01, 0.003, 0.02, 0.02], "observe_actions": 2}
"""Every model on, pushes frequent enough to happen in a short test."""
BACKENDS = ["numpy", "numba"]


def float32(action):
    return np.array([action], dtype=np.float32)


# The actuator ------------------------------------------------------------------------------------------

def test_delay_applies_each_action_k_steps_later():
    env = SegwayEnv(action_delay=2)
    env.reset(options={"state": [0, 0, 0, 0]})
    torques = [env.step(float32(a))[4]["torque"] for a in (0.5, -0.25, 0.0, 0.0, 0.0)]
    assert torques == [0.0, 0.0, 0.5 * 200, -0.25 * 200, 0.0]


def test_lag_follows_the_first_order_response_exactly():
    tau, dt = 0.05, 0.01
    env = SegwayEnv(motor_time_constant=tau, dt=dt)
    env.reset(options={"state": [0, 0, 0, 0]})
    for n in range(1, 8):
        torque = env.step(float32(1.0))[4]["torque"]
        assert torque == pytest.approx(200 * (1 - math.exp(-n * dt / tau)), rel=1e-12)
    # The mechanics see the lagging torque within each step, not the command.
    direct = SegwayEnv(dt=dt)
    direct.reset(options={"state": [0, 0, 0, 0]})
    direct.step(float32(1.0))
    env.reset(options={"state": [0, 0, 0, 0]})
    env.step(float32(1.0))
    assert abs(env.state[2]) < abs(direct.state[2])


def test_torque_noise_has_its_standard_deviation_and_saturates():
    env = SegwayEnv(torque_noise=10.0)
    env.reset(seed=0, options={"state": [0, 0, 0, 0]})
    deviations = []
    for _ in range(2000):
        env.reset(options={"state": [0, 0, 0, 0]})
        deviations.append(env.step(float32(0.25))[4]["torque"] - 50.0)
    assert np.std(deviations) == pytest.approx(10.0, rel=0.06) and abs(np.mean(deviations)) < 0.7
    env.reset(options={"state": [0, 0, 0, 0]})
    assert all(abs(env.step(float32(1.0))[4]["torque"]) <= 200.0 for _ in range(50))


# The sensor ----------------------------------------------------------------------------------------------

def test_sensor_corrupts_the_observation_not_the_state():
    env = SegwayEnv(obs_noise=[0.0, 0.01, 0.0, 0.0], tilt_bias=0.05, position_resolution=0.01, reset_noise=0.0)
    obs, _ = env.reset(seed=1, options={"state": [0.1234, 0.02, 0.0, 0.0]})
    bias = env.unwrapped._tilt_bias
    assert 0 < abs(bias) <= 0.05
    np.testing.assert_array_equal(env.state, [0.1234, 0.02, 0.0, 0.0])  # exact
    assert obs[0] == pytest.approx(0.12, abs=1e-7)  # the encoder's nearest count
    readings = [obs[1]]
    for _ in range(400):
        obs = env.step(float32(0.0))[0]
        readings.append(obs[1] - env.state[1])
        assert obs[0] == pytest.approx(round(env.state[0] / 0.01) * 0.01, abs=1e-7)
        assert obs[2] == np.float32(env.state[2]) and obs[3] == np.float32(env.state[3])
        if abs(env.state[1]) > 0.3:
            break
    errors = np.array(readings[1:])
    assert np.mean(errors) == pytest.approx(bias, abs=0.003) and np.std(errors) == pytest.approx(0.01, rel=0.25)
    env.reset()
    assert env.unwrapped._tilt_bias != bias  # a new bias each episode


def test_observed_actions_are_the_last_ones_most_recent_first():
    env = gym.make("Segway-v0", observe_actions=3)
    assert env.observation_space.shape == (7,)
    assert list(env.observation_space.low[4:]) == [-1, -1, -1] and list(env.observation_space.high[4:]) == [1, 1, 1]
    obs, _ = env.reset(seed=0)
    assert list(obs[4:]) == [0, 0, 0]
    for action in (0.5, -0.25, 3.0):
        obs = env.step(float32(action))[0]
    assert list(obs[4:]) == [1.0, -0.25, 0.5]  # clipped, as applied


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("action_delay", [0, 2])
def test_a_batch_observes_its_last_actions_with_or_without_a_delay(backend, action_delay):
    """The numba backend once kept no history without a delay, so that observe_actions=1 read zeros."""
    env = SegwayVectorEnv(3, backend=backend, observe_actions=1, action_delay=action_delay)
    env.reset(seed=0)
    for action in (0.5, -0.25):
        obs = env.step(np.full((3, 1), action, dtype=np.float32))[0]
    assert obs[:, 4].tolist() == [-0.25] * 3


# Machines and pushes ------------------------------------------------------------------------------------------

def test_each_episode_draws_its_machine_and_reports_it():
    env = SegwayEnv(param_ranges={"body_mass": [50, 60], "max_torque": [100, 110]})
    masses = set()
    for seed in range(20):
        _, info = env.reset(seed=seed)
        params = info["params"]
        assert 50 <= params["body_mass"] <= 60 and 100 <= params["max_torque"] <= 110
        assert params["body_length"] == SegwayParams().body_length
        assert env.unwrapped.params.body_mass == params["body_mass"]
        masses.add(params["body_mass"])
        assert env.step(float32(1.0))[4]["torque"] == params["max_torque"]
    assert len(masses) == 20


def test_every_env_of_a_batch_has_its_own_machine():
    env = SegwayVectorEnv(64, param_ranges={"body_mass": [50, 150]})
    _, info = env.reset(seed=0)
    masses = info["params"]["body_mass"]
    assert info["_params"].all() and len(set(masses)) == 64
    np.testing.assert_array_equal(env.machines["body_mass"], masses)


def test_pushes_arrive_at_their_rate_with_their_force_and_duration():
    dt, rate, duration = 0.01, 2.0, 0.05
    env = SegwayEnv(push_rate=rate, push_force=[40, 60], push_duration=duration, dt=dt)
    env.reset(seed=0)
    forces = []
    for _ in range(20000):
        env.unwrapped._state = (0.0, 0.0, 0.0, 0.0)  # held upright: only the push process is under test
        forces.append(env.step(float32(0.0))[4]["push_force"])
    forces = np.array(forces)
    active = forces != 0
    # Each push has its own random force, so a push is a run of one value (two may follow back to back).
    boundaries = np.flatnonzero(np.diff(np.r_[0.0, forces, 0.0]) != 0)
    runs = [(forces[a], b - a) for a, b in zip(boundaries[:-1], boundaries[1:], strict=True) if forces[a] != 0]
    assert {length for _, length in runs} == {5}
    assert np.all((np.abs(forces[active]) >= 40) & (np.abs(forces[active]) <= 60))
    # Poisson arrivals while idle: mean idle time 1 / rate.
    idle_seconds = (len(forces) - active.sum()) * dt
    assert len(runs) / idle_seconds == pytest.approx(rate, rel=0.1)
    assert 0.4 < (forces[active] > 0).mean() < 0.6  # both directions


def test_a_push_moves_the_machine_as_its_force_says():
    still = SegwayEnv(reset_noise=0.0)
    still.reset(seed=0)
    pushed = SegwayEnv(reset_noise=0.0, push_rate=1000.0, push_force=[100, 100], push_duration=1.0)
    pushed.reset(seed=0)
    force = pushed.unwrapped._push[2]
    state = pushed.state
    expected = physics.integrate(tuple(state), 0.0, 0.01, 1, physics.model(SegwayParams()), force=force)
    pushed.step(float32(0.0))
    still.step(float32(0.0))
    np.testing.assert_array_equal(pushed.state, expected)
    assert np.sign(pushed.state[2]) == np.sign(force) and still.state[2] == 0.0


# Seeding and equality ------------------------------------------------------------------------------------------

def run(env, actions, seed, vector=False):
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for action in actions:
        out = env.step(action if vector else action[0])
        trace.append(np.concatenate([np.ravel(out[0]), np.ravel(out[1])]))
        if not vector and (out[2] or out[3]):
            trace.append(env.reset()[0])
    return np.concatenate([np.ravel(t) for t in trace])


@pytest.mark.parametrize("make", [lambda: SegwayEnv(**EVERYTHING),
                                  lambda: SegwayVectorEnv(8, max_episode_steps=50, backend="numpy", **EVERYTHING)])
def test_the_same_seed_gives_the_same_machines_noise_and_pushes(make):
    vector = isinstance(make(), SegwayVectorEnv)
    actions = np.random.default_rng(0).uniform(-1, 1, (200, 8 if vector else 1, 1)).astype(np.float32)
    first, second = run(make(), actions, 5, vector), run(make(), actions, 5, vector)
    other = run(make(), actions, 6, vector)
    np.testing.assert_array_equal(first, second)
    assert first.shape != other.shape or not np.array_equal(first, other)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_batch_of_one_is_the_single_env_with_every_model_on(backend):
    """The two envs draw in one order, so the same seed gives the same episodes, across autoresets."""
    single = SegwayEnv(**EVERYTHING)
    batch = SegwayVectorEnv(1, backend=backend, max_episode_steps=10**6, **EVERYTHING)
    obs, info = single.reset(seed=3)
    batch_obs, batch_info = batch.reset(seed=3)
    np.testing.assert_array_equal(obs, batch_obs[0])
    assert info["params"] == {k: v[0] for k, v in batch_info["params"].items()}
    actions = np.random.default_rng(1).uniform(-1, 1, (600, 1)).astype(np.float32)
    episodes = pushes = 0
    for action in actions:
        obs, reward, terminated, _, info = single.step(action)
        batch_obs, batch_reward, batch_terminated, _, batch_info = batch.step(action[None])
        np.testing.assert_allclose(batch.state[0], single.state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch_obs[0], obs, rtol=1e-6, atol=1e-9)
        assert batch_reward[0] == pytest.approx(reward, abs=1e-12) and batch_terminated[0] == terminated
        for key in ("torque", "push_force", "cost", "energy"):
            assert batch_info[key][0] == pytest.approx(info[key], rel=1e-12, abs=1e-9), key
        pushes += info["push_force"] != 0
        if terminated:
            episodes += 1
            obs, info = single.reset()
            batch_obs = batch.step(action[None])[0]  # NEXT_STEP: the batch resets now
            np.testing.assert_array_equal(obs, batch_obs[0])
            assert info["params"] == {k: v[0] for k, v in batch.machines.items()}
    assert episodes >= 3 and pushes > 10


@pytest.mark.parametrize("backend", BACKENDS)
def test_env_i_of_a_batch_is_a_single_env_given_the_same_draws(backend, monkeypatch):
    """Record what the batch draws for each env (machine, bias, pushes, noise); replayed into a single env,
    env i's trajectory and observations come out the same."""
    n, steps = 5, 120
    batch = SegwayVectorEnv(n, backend=backend, max_episode_steps=10**6, **EVERYTHING)
    obs, _ = batch.reset(seed=0)
    start, machine, bias = batch.state, batch._machine_table.copy(), batch._tilt_bias.copy()
    push = tuple(a.copy() for a in batch._push)
    noise = {"torque": [], "obs": []}
    reschedules = {}  # step -> (envs whose push ended, their next pushes)
    draw, schedule, step = batch._draw_normals, type(batch.task.pushes).schedule, [0]

    def recording_draw(out, columns, where=None):
        draw(out, columns, where)
        noise["torque" if out is batch._torque_noise else "obs"].append(out[:, columns].copy())

    def recording_schedule(model, rng, now, dt):
        result = schedule(model, rng, now, dt)
        # Drawn during the step, before its step count moves on: the envs whose push ends with this step.
        reschedules[step[0]] = (np.flatnonzero(batch._steps + 1 == batch._push[1]).tolist(), result)
        return result

    monkeypatch.setattr(batch, "_draw_normals", recording_draw)
    monkeypatch.setattr(type(batch.task.pushes), "schedule", recording_schedule)
    policy = lqr(batch.task)  # balances, so that every env stays in its first episode
    actions, observations, states = [], [], []
    for t in range(steps):
        step[0] = t
        actions.append(policy(obs[:, :4]))
        obs = batch.step(actions[-1])[0]
        observations.append(obs)
        states.append(batch.state)
        assert not batch._prev_done.any(), "the replay covers one episode per env"
    monkeypatch.undo()
    assert reschedules, "some push ended and was rescheduled"

    for i in range(n):
        env = SegwayEnv(**EVERYTHING)
        env.reset(seed=0)
        inner = env.unwrapped
        inner._state = tuple(start[i])
        inner._params = SegwayParams(*machine[:, i])
        inner._segway, inner._max_torque = physics.model(inner._params), inner._params.max_torque
        inner._tilt_bias, inner._push = bias[i], tuple(a[i].item() for a in push)
        class Replay:  # env i's draws, in the order the single env asks for them
            def __init__(self, i):
                self.torque = iter(draws[i, 0] for draws in noise["torque"])
                self.obs = iter(draws[i] for draws in noise["obs"])

            def standard_normal(self, size=None):
                return next(self.torque) if size is None else next(self.obs)

        inner._np_random = Replay(i)
        for t, action in enumerate(actions):
            if t in reschedules and i in reschedules[t][0]:
                k = reschedules[t][0].index(i)
                replayed = tuple(values[k:k + 1] for values in reschedules[t][1])
                monkeypatch.setattr(type(inner.task.pushes), "schedule", lambda *_, r=replayed: r)
            obs = env.step(action[i])[0]
            monkeypatch.undo()
            np.testing.assert_allclose(env.state, states[t][i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(obs, observations[t][i], rtol=1e-6, atol=1e-9)


def test_numpy_and_numba_backends_agree_with_every_model_on():
    n = 300
    actions = np.random.default_rng(11).uniform(-1.5, 1.5, (200, n, 1))
    envs = [SegwayVectorEnv(n, max_episode_steps=80, backend=b, substeps=2, **EVERYTHING) for b in BACKENDS]
    outputs = [env.reset(seed=5) for env in envs]
    np.testing.assert_array_equal(outputs[0][0], outputs[1][0])
    for action in actions:
        step_backends_alike(envs, action)


def test_the_robust_env_is_registered_with_its_documented_defaults():
    env = gym.make("SegwayRobust-v0")
    assert env.spec.max_episode_steps == 1000 and env.spec.kwargs == ROBUST_DEFAULTS
    task = env.unwrapped.task
    assert task.machine.enabled and task.sensor.noisy and task.actuator.action_delay == 1
    assert task.pushes.enabled and env.observation_space.shape == (5,)
    vector = gym.make_vec("SegwayRobust-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert vector.task == task


# Validation -------------------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "kwargs, name",
    [({"param_ranges": {"body_mass": [10, 5]}}, "param_ranges"), ({"param_ranges": {"mass": [1, 2]}}, "param_ranges"),
     ({"param_ranges": {"body_mass": [0, 5]}}, "body_mass"), ({"param_ranges": [1, 2]}, "param_ranges"),
     ({"param_ranges": {"body_mass": 5}}, "param_ranges"),
     ({"obs_noise": -0.1}, "obs_noise"), ({"obs_noise": [0.1, 0.1]}, "obs_noise"), ({"obs_noise": "0.1"}, "obs_noise"),
     ({"tilt_bias": float("nan")}, "tilt_bias"), ({"tilt_bias": 2.0}, "tilt_bias"),
     ({"position_resolution": -1}, "position_resolution"), ({"motor_time_constant": -0.1}, "motor_time_constant"),
     ({"motor_time_constant": True}, "motor_time_constant"), ({"action_delay": 1.5}, "action_delay"),
     ({"action_delay": -1}, "action_delay"), ({"torque_noise": float("inf")}, "torque_noise"),
     ({"push_rate": -1}, "push_rate"), ({"push_force": [5, 1]}, "push_force"), ({"push_force": 3}, "push_force"),
     ({"push_duration": 0}, "push_duration"), ({"observe_actions": -1}, "observe_actions"),
     ({"observe_actions": 2.0}, "observe_actions")],
)
@pytest.mark.parametrize("cls", [SegwayEnv, SegwayVectorEnv])
def test_bad_disturbance_arguments_raise_naming_them(cls, kwargs, name):
    with pytest.raises(ValueError, match=name):
        cls(**kwargs)


def test_the_models_are_off_by_default():
    task = task_module.SegwayTask()
    assert task.nominal and SegwayEnv().observation_space.shape == (4,)
    assert not SegwayEnv(param_ranges={}).task.machine.enabled
