"""The Gymnasium contract, once for every registered id of every family and every backend.

In the manner of Gymnasium's own ``tests/envs/test_envs.py``: what any env id must keep is written once
here, parametrised over :data:`segway_gym.ALL_ENV_IDS` (each family's single-env backends, and both
backends of its batch), so that a new family or id is held to it without a line added. What a family
does beyond the contract (its physics, paths, disturbances, controllers) is tested in its own folder.
"""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import segway_gym
from segway_gym.envs.core.contract import MAX_EPISODE_STEPS, PARAMS_INFO
from segway_gym.envs.registration import FAMILIES, family_of

ENV_CASES = [(env_id, backend) for family in FAMILIES for env_id in family.ids
             for backend in (family.env_backends or (None,))]
"""(id, the single env's backend, None where it has one): every way to make a single env."""
BATCH_CASES = [(env_id, backend) for env_id in segway_gym.ALL_ENV_IDS for backend in ("numpy", "numba")]
"""(id, backend): every way to make a batch."""


def case_id(case) -> str:
    env_id, backend = case
    return env_id if backend is None else f"{env_id}-{backend}"


def make(env_id: str, backend: str | None, **kwargs) -> gym.Env:
    return gym.make(env_id, **({} if backend is None else {"backend": backend}), **kwargs)


def actions(space: gym.spaces.Box, count: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (count, *space.shape)).astype(np.float32)


def test_every_family_registers_ids_and_every_id_has_one_family():
    assert segway_gym.ALL_ENV_IDS == tuple(env_id for family in FAMILIES for env_id in family.ids)
    assert len(set(segway_gym.ALL_ENV_IDS)) == len(segway_gym.ALL_ENV_IDS)
    for family in FAMILIES:
        for env_id in family.ids:
            assert family_of(env_id) is family and env_id in gym.registry


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_both_checkers_pass_without_a_warning(case):
    gym_check_env(make(*case).unwrapped, skip_render_check=True)
    gym_check_env(make(*case, render_mode="rgb_array").unwrapped)
    sb3_check_env(make(*case).unwrapped, warn=True)


@pytest.mark.parametrize("env_id", segway_gym.ALL_ENV_IDS)
def test_registration_time_limit_classes_and_spaces(env_id):
    family = family_of(env_id)
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == MAX_EPISODE_STEPS
    assert isinstance(env.unwrapped, family.env_class())
    assert isinstance(env.unwrapped.task, family.task_class())
    assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.observation_space.dtype == np.float32
    envs = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, family.batch_class())
    assert envs.single_observation_space == env.observation_space
    assert envs.single_action_space == env.action_space
    env.reset(seed=0)
    assert len(env.unwrapped.state) == len(family.state_names)


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_same_seed_same_episode_another_seed_another(case):
    def run(seed):
        env = make(*case)
        out = [env.reset(seed=seed)[0]]
        out += [env.step(a)[0] for a in actions(env.action_space, 50)]
        return np.array(out)

    np.testing.assert_array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_observations_stay_in_the_space_rewards_in_bounds_and_info_keeps_its_keys(case):
    env = make(*case)
    obs, info = env.reset(seed=0)
    keys = set(info) - {PARAMS_INFO}  # a reset's own: the episode's machine, where it is drawn
    assert obs in env.observation_space
    ended = 0
    for a in actions(env.action_space, 1500):
        obs, reward, terminated, truncated, info = env.step(a)
        assert obs in env.observation_space and set(info) == keys
        assert 0.0 <= reward <= 1.0 and isinstance(terminated, bool) and isinstance(truncated, bool)
        if terminated or truncated:
            ended += 1
            obs, _ = env.reset()
    assert ended >= 2  # random actions end episodes: the ends were checked too


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_a_bad_action_is_refused_naming_it_and_changes_nothing(case):
    env = make(*case)
    env.reset(seed=0)
    before = env.unwrapped.state
    width = env.action_space.shape[0]
    for bad in (np.full(width, np.nan), np.zeros(width + 1), "0.1", None, [True] * width):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
        np.testing.assert_array_equal(env.unwrapped.state, before)
    with pytest.raises(gym.error.ResetNeeded):
        make(*case).unwrapped.step(np.zeros(width, dtype=np.float32))


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_the_env_pickles_and_deep_copies_in_every_state(case):
    """Made, reset, mid-episode (a frame drawn) and ended: a copy continues exactly as the original."""
    env = make(*case, render_mode="rgb_array")
    steps = actions(env.action_space, 30, seed=1)
    for stage in ("made", "reset", "mid", "ended"):
        if stage == "reset":
            env.reset(seed=1)
        elif stage == "mid":
            for a in steps:
                env.step(a)
            env.render()
        elif stage == "ended":
            full = np.ones(env.action_space.shape, dtype=np.float32)
            while not env.step(full)[2]:
                pass
        for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
            twin = copy.deepcopy(env)
            if stage in ("made", "ended"):
                clone.reset(seed=3)
                twin.reset(seed=3)
            for a in steps:  # state, generator, buffers and all: the same observations, rewards and ends
                ours, theirs = clone.step(a), twin.step(a)
                np.testing.assert_array_equal(ours[0], theirs[0], err_msg=stage)
                assert ours[1:4] == theirs[1:4], stage
            np.testing.assert_array_equal(clone.unwrapped.state, twin.unwrapped.state, err_msg=stage)
            if stage == "mid":
                np.testing.assert_array_equal(clone.render(), twin.render())
    env.close()


@pytest.mark.parametrize("case", BATCH_CASES, ids=case_id)
def test_the_batch_seeds_pickles_and_deep_copies(case):
    env_id, backend = case
    envs = family_of(env_id).batch_class()(3, backend=backend, **gym.spec(env_id).kwargs)
    obs, _ = envs.reset(seed=0)
    assert obs in envs.observation_space
    steps = actions(envs.action_space, 20)
    for a in steps[:10]:
        envs.step(a)
    for clone in (pickle.loads(pickle.dumps(envs)), copy.deepcopy(envs)):
        twin = copy.deepcopy(envs)
        for a in steps[10:]:
            np.testing.assert_array_equal(clone.step(a)[0], twin.step(a)[0])
        np.testing.assert_array_equal(clone.state, twin.state)
    again = family_of(env_id).batch_class()(3, backend=backend, **gym.spec(env_id).kwargs)
    np.testing.assert_array_equal(again.reset(seed=0)[0], obs)


def compiled_variants() -> dict[str, int]:
    """How many variants numba has compiled (or loaded) of each kernel of every family, in this process."""
    import importlib

    counts = {}
    for family in FAMILIES:
        module = importlib.import_module(family.batch.partition(":")[0].rpartition(".")[0] + ".kernels")
        for name, kernel in vars(module).items():
            if hasattr(kernel, "signatures") and hasattr(kernel, "py_func"):
                counts[f"{family.name}.{name}"] = len(kernel.signatures)
    return counts


@pytest.mark.parametrize("env_id", segway_gym.ALL_ENV_IDS)
def test_a_reset_a_step_and_an_autoreset_of_one_task_run_one_compiled_variant(env_id):
    """Each variant costs numba 10-40 s to compile: what a reset, a step, an autoreset and a partial reset of
    one task hand the kernels differs in values only (empty index arrays, flags, one array layout)."""
    pytest.importorskip("numba")
    envs = family_of(env_id).batch_class()(3, backend="numba", max_episode_steps=3, **gym.spec(env_id).kwargs)
    before = compiled_variants()
    envs.reset(seed=0)
    for a in actions(envs.action_space, 8):  # through two autoresets
        envs.step(a)
    envs.reset(seed=1, options={"reset_mask": np.array([True, False, True])})
    grown = {name: count - before[name] for name, count in compiled_variants().items() if count > before[name]}
    assert all(count == 1 for count in grown.values()), grown
