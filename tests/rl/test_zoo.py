"""The packaged hyperparameter files as RL Baselines3 Zoo configs: parsing, wrappers, and RL Zoo itself."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import segway_gym
from segway_gym.envs.wrappers import ShapedReward, ShorterEpisodes, as_env_kwargs, wrapper_class
from segway_gym.errors import ConfigError
from segway_gym.rl.algorithms import ALGORITHMS, algorithm_class
from segway_gym.rl.config import check_batched
from segway_gym.rl.hyperparams import (
    HYPERPARAMS_DIR,
    SECTIONS,
    algorithm_kwargs,
    complete,
    load_hyperparams,
    parse_python_dict,
    resolve_policy,
)

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted(HYPERPARAMS_DIR.glob("*.yml"))
"""One file per algorithm, named as RL Zoo names them."""
ALL_FILES = sorted(HYPERPARAMS_DIR.rglob("*.yml"))
"""Those and the variants for one purpose, a folder each (roa/ppo.yml: a larger region of attraction)."""


def file_id(path: Path) -> str:
    return str(path.relative_to(HYPERPARAMS_DIR).with_suffix(""))
# What RL Zoo's ExperimentManager takes out of an env's entry before the rest goes to the algorithm.
ZOO_KEYS = {"n_timesteps", "n_envs", "policy", "normalize", "env_wrapper", "env_kwargs", "noise_type", "noise_std",
            "frame_stack", "callback", "vec_env_wrapper", "monitor_kwargs"}


def test_every_algorithm_has_a_packaged_file():
    assert {path.stem for path in FILES} == set(ALGORITHMS)


@pytest.mark.parametrize("path", ALL_FILES, ids=file_id)
def test_packaged_files_hold_only_what_rl_zoo_passes_on(path):
    """RL Zoo hands every key it does not know to the algorithm: each must be a constructor argument."""
    data = yaml.safe_load(path.read_text())
    accepted = set(__import__("inspect").signature(algorithm_class(path.stem).__init__).parameters)
    for env_id, hyperparams in data.items():
        if env_id in SECTIONS:
            continue
        assert env_id in gym.registry
        assert set(hyperparams) - ZOO_KEYS <= accepted, path
        for key in ("policy_kwargs", "normalize"):  # RL Zoo evals strings and takes mappings as they are
            assert isinstance(hyperparams.get(key, {}), (str, dict, bool)), key


@pytest.mark.parametrize("path", ALL_FILES, ids=file_id)
def test_train_py_reads_policy_kwargs_as_rl_zoo_evaluates_them(path):
    data = yaml.safe_load(path.read_text())
    for env_id in (key for key in data if key not in SECTIONS):
        raw = data[env_id]
        hp = complete(load_hyperparams(path.stem, env_id, path), path.stem)
        ours = algorithm_kwargs(hp, path.stem).get("policy_kwargs", {})
        if isinstance(raw.get("policy_kwargs"), str):  # our own file: evaluating it is what RL Zoo does, with
            # only RL Zoo's own names; an extractor named as a string is what the mirror policies resolve
            from segway_gym.rl.symmetric import named_extractor

            zoo = named_extractor(eval(raw["policy_kwargs"], {"nn": torch.nn, "th": torch, "dict": dict}))  # noqa: S307
            assert ours == zoo
        policy = resolve_policy(hp["policy"], path.stem, hp.get("normalize"))
        if "." in raw["policy"]:  # a class by dotted path: the very class RL Zoo imports
            module, _, name = raw["policy"].rpartition(".")
            assert policy is getattr(__import__(module, fromlist=[name]), name)


def test_train_py_section_is_merged_and_hidden_from_rl_zoo():
    assert load_hyperparams("sac", "Segway-v0")["eval_freq"] == 2000
    assert "eval_freq" not in yaml.safe_load((HYPERPARAMS_DIR / "sac.yml").read_text())["Segway-v0"]


@pytest.mark.parametrize(("text", "expected"), [
    ("dict(net_arch=[64, 64], activation_fn=nn.Tanh)", {"net_arch": [64, 64], "activation_fn": "nn.Tanh"}),
    ("dict(a=dict(b=(1, 2)), c={'d': None}, e=True, f=-1e-3)",
     {"a": {"b": [1, 2]}, "c": {"d": None}, "e": True, "f": -1e-3}),
    ("dict()", {}),
])
def test_parse_python_dict(text, expected):
    assert parse_python_dict(text, "policy_kwargs") == expected


@pytest.mark.parametrize("text", [
    "__import__('os').system('touch /tmp/segway_gym_pwned')",
    "dict(a=__import__('os').system('touch /tmp/segway_gym_pwned'))",
    "dict(a=open('/etc/passwd').read())",
    "dict(a=(lambda: 1)())",
    "dict(**{'a': 1})",
    "dict(a=nn.Tanh())",
    "dict(a=[x for x in range(3)])",
    "dict(a=1",
])
def test_parse_python_dict_runs_no_code(text):
    with pytest.raises(ConfigError, match="policy_kwargs"):
        parse_python_dict(text, "policy_kwargs")
    assert not Path("/tmp/segway_gym_pwned").exists()


@pytest.mark.parametrize(("override", "message"), [
    ("policy_kwargs:dict(activation_fn=nn.NoSuchThing)", "activation_fn"),
    ("policy_kwargs:dict(net_arch=[8], activation_fn=os.system)", "activation_fn"),
    ("policy:stable_baselines3.common.monitor.Monitor", "not an SB3 policy"),
    ("policy:os.path.join", "only classes of segway_gym, stable_baselines3"),
    ("policy:segway_gym.rl.symmetric.NoSuchPolicy", "no such class"),
    ("env_wrapper:[gymnasium.wrappers.ClipReward]", "batched env equals only"),
    ("env_wrapper:[{segway_gym.envs.wrappers.ShapedReward: {mass: 2}}]", "unexpected weight"),
    ("callback:my.Callback", "does not support"),
    ("frame_stack:0", "frame_stack"),
    ("frame_stack:65", "frame_stack must be at most 64"),
])
def test_bad_zoo_settings_are_refused_in_one_line(override, message):
    key, _, value = override.partition(":")
    with pytest.raises(ConfigError, match=message) as error:
        hp = complete({**load_hyperparams("ppo", "Segway-v0"), key: yaml.safe_load(value)}, "ppo")
        resolve_policy(hp["policy"], "ppo", hp.get("normalize"))
        algorithm_kwargs(hp, "ppo")
        check_batched("Segway-v0", hp)  # what the default --vec-env batched needs
    assert "\n" not in str(error.value)


def test_a_mirror_policy_by_dotted_path_still_refuses_vecnormalize():
    with pytest.raises(ConfigError, match="VecNormalize"):
        complete({**load_hyperparams("ppo", "Segway-v0"), "normalize": True}, "ppo")


@pytest.mark.parametrize("env_id", ["Segway-v0", "SegwayRobust-v0"])
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_wrappers_equal_the_env_arguments_train_py_gives_the_batch(algo, env_id):
    """RL Zoo wraps each env; train.py's batched env takes the arguments instead: the same episodes."""
    entries = load_hyperparams(algo, "Segway-v0")["env_wrapper"]
    wrapped = wrapper_class(entries)(gym.make(env_id))
    direct = gym.make(env_id, **as_env_kwargs(entries))
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (600, 1)).astype(np.float32)
    wrapped.reset(seed=4), direct.reset(seed=4)
    episodes = 0
    for action in actions:
        a, b = wrapped.step(action), direct.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        if a[2] or a[3]:
            episodes += 1
            np.testing.assert_array_equal(wrapped.reset()[0], direct.reset()[0])
    assert episodes >= 2


def test_sb3_evaluation_sees_the_shorter_episodes_end():
    """SB3 puts its Monitor inside the env_wrapper entries: a balancing policy's episodes must still end there
    (a TimeLimit outside the Monitor made RL Zoo's evaluation wait forever)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    from segway_gym.control.planar.baselines import baseline

    lqr = baseline("lqr", {})

    class LQRModel:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return lqr(obs), None

    venv = make_vec_env("Segway-v0", n_envs=2, seed=0,
                        wrapper_class=wrapper_class(load_hyperparams("ppo", "Segway-v0")["env_wrapper"]))
    _, lengths = evaluate_policy(LQRModel(), venv, n_eval_episodes=4, return_episode_rewards=True, warn=False)
    assert lengths == [250] * 4


def test_shorter_episodes_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="longer than the env's 1000"):
        ShorterEpisodes(gym.make("Segway-v0"), max_episode_steps=2000)
    with pytest.raises(ValueError, match="no TimeLimit"):
        ShorterEpisodes(segway_gym.SegwayEnv(), max_episode_steps=10)
    with pytest.raises(ValueError, match="positive integer"):
        ShorterEpisodes(gym.make("Segway-v0"), max_episode_steps=2.5)


def test_shaped_reward_refuses_unknown_weights():
    with pytest.raises(TypeError, match="mass"):
        ShapedReward(gym.make("Segway-v0"), mass=2.0)


def test_env_kwargs_of_a_file_are_the_runs_task(tmp_path):
    from segway_gym.rl.config import new_config, task_kwargs

    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({"Segway-v0": {**load_hyperparams("ppo", "Segway-v0"),
                                                  "env_kwargs": {"tilt_limit": 0.4}}}))
    config = new_config("ppo", None, ["dt:0.02"], 0, "batched", "cpu", 1, path, [])
    assert config["env_kwargs"] == {"tilt_limit": 0.4, "dt": 0.02}
    assert task_kwargs(config)["tilt_limit"] == 0.4
    assert "env_kwargs" not in config["hyperparams"]


def skip_without_rl_zoo() -> None:
    """Skip where RL Zoo is not installed, without importing it here: its import replaces gymnasium's TimeLimit
    with its own for the whole process (rl_zoo3.gym_patches), which truncates no episode that terminated on its
    last step, so every later test in the worker would see another Gymnasium."""
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("needs rl_zoo3 (pip install 'segway-gym[zoo]')")


ENTRIES = {path: [env_id for env_id in yaml.safe_load(path.read_text()) if env_id not in SECTIONS]
           for path in ALL_FILES}
"""Every entry of every packaged hyperparameter file: {file: its env ids}."""

# RL Zoo's own command, unmodified, once per entry: in one process per file, as ``python -m rl_zoo3.train`` would
# run each (importing torch, SB3 and RL Zoo once per file rather than once per entry halves the test's time).
ZOO_TRAIN_EACH = """
import json, sys
import rl_zoo3.train
for argv in json.loads(sys.argv[1]):
    sys.argv = ["rl_zoo3.train", *argv]
    rl_zoo3.train.train()
"""


@pytest.mark.slow
@pytest.mark.parametrize("path", ALL_FILES, ids=file_id)
def test_unmodified_rl_zoo_trains_every_entry_of_every_packaged_file(path, tmp_path):
    skip_without_rl_zoo()
    algo = path.stem
    commands = []
    for env_id in ENTRIES[path]:
        argv = ["--algo", algo, "--env", env_id, "--gym-packages", "segway_gym", "-conf", str(path), "-n", "600",
                "-f", str(tmp_path), "--seed", "1", "--log-interval", "-1", "--eval-freq", "300",
                "--eval-episodes", "2"]
        if algo in ("sac", "td3"):
            argv += ["--hyperparams", "learning_starts:100"]
        commands.append(argv)
    result = subprocess.run([sys.executable, "-c", ZOO_TRAIN_EACH, json.dumps(commands)], capture_output=True,
                            text=True, cwd=ROOT, timeout=120 + 60 * len(commands),
                            env={"PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "SDL_VIDEODRIVER": "dummy"})
    assert result.returncode == 0, result.stderr[-3000:]
    for env_id in ENTRIES[path]:
        run = tmp_path / algo / f"{env_id}_1"
        assert (run / f"{env_id}.zip").is_file(), env_id
        assert (run / env_id / "config.yml").is_file(), env_id


# Gymnasium's checker warns about any wrapper at all; every other warning still fails.
@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_wrapped_training_env_passes_the_checkers(algo):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    wrap = wrapper_class(load_hyperparams(algo, "Segway-v0")["env_wrapper"])
    gym_check_env(wrap(gym.make("Segway-v0")), skip_render_check=True)
    sb3_check_env(wrap(gym.make("Segway-v0")), warn=True)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_wrapped_training_env_pickles_and_deep_copies(algo):
    import copy
    import pickle

    from segway_gym.control.planar.baselines import baseline

    lqr = baseline("lqr", {})
    env = wrapper_class(load_hyperparams(algo, "Segway-v0")["env_wrapper"])(gym.make("Segway-v0"))
    obs, _ = env.reset(seed=2)
    obs = env.step(lqr(obs[None])[0])[0]
    for twin in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        state = obs
        for _ in range(300):  # past the shortened limit: the copy keeps it
            action = lqr(state[None])[0]
            a, b = env.step(action), twin.step(action)
            np.testing.assert_array_equal(a[0], b[0])
            assert a[1:4] == b[1:4]
            state = a[0]
            if a[2] or a[3]:
                break
        assert a[3] and not a[2]  # truncated at 250, balancing
        obs, _ = env.reset(seed=2)
        obs = env.step(lqr(obs[None])[0])[0]


@pytest.mark.slow
def test_rl_zoo_optimize_runs_to_its_report_on_a_file_of_plain_policies(tmp_path):
    # (On ppo.yml RL Zoo's own sampler draws ReLU, which the mirror actor refuses: docs/training.md says why
    # segway-gym tune searches the packaged search: space instead.)
    skip_without_rl_zoo()
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "a2c", "--env", "Segway-v0", "--gym-packages",
               "segway_gym", "-conf", str(HYPERPARAMS_DIR / "a2c.yml"), "-optimize", "--n-trials", "2",
               "--n-timesteps", "1024", "--n-jobs", "1", "--sampler", "random", "--pruner", "none", "--seed", "0",
               "-f", str(tmp_path), "--eval-episodes", "2", "--n-evaluations", "1"]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=600,
                            env={"PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "SDL_VIDEODRIVER": "dummy"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert list(tmp_path.rglob("report_*.csv"))
