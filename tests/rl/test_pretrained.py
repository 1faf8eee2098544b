"""The shipped agents: pickle-free, documented by their manifest, and still as good as it says."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import segway_gym
from segway_gym import pretrained
from segway_gym.control.families import control_of
from segway_gym.envs import registration
from segway_gym.export import ExportError

ROOT = Path(__file__).resolve().parents[2]
AGENTS = pretrained.available()


def test_every_registered_env_ships_ppo_and_sac():
    assert {("Segway-v0", "ppo"), ("Segway-v0", "sac")} <= set(AGENTS)
    assert {env_id for env_id, _ in AGENTS} <= set(registration.ALL_ENV_IDS)


@pytest.mark.parametrize(("env_id", "algo"), AGENTS)
def test_manifest_says_how_each_was_trained(env_id, algo):
    entry = pretrained.entry(env_id, algo)
    training = entry["training"]
    # An agent is named by its algorithm, or, trained with a variant's file, by the algorithm and the variant;
    # serial/ holds the packaged files as they were before the parallel trainer.
    assert training["env_id"] == env_id
    variant = (training.get("hyperparams") or "").removeprefix("serial/")
    default = variant in ("", f"{training['algo']}.yml")
    assert algo == training["algo"] if default else algo.startswith(training["algo"] + "-")
    assert isinstance(training["seed"], int) and training["steps"] > 0
    assert len(training["commit"].split("-")[0]) == 40 and not training["commit"].endswith("dirty")
    command = training["command"].split()
    assert training["config"]["policy"] and (command[0].endswith("train.py") or command[:2] == [
        command[0], "train"] and command[0].endswith("segway-gym"))  # train.py, or the console command
    path = pretrained.path(env_id, algo)
    assert path.stat().st_size < 100_000  # a few tens of KB
    with np.load(path, allow_pickle=False) as data:  # plain arrays: no pickle needed, none allowed
        assert "metadata" in data.files
    policy = pretrained.load(env_id, algo)
    assert policy.metadata["env_id"] == env_id and policy.metadata["algo"] == training["algo"]


@pytest.mark.parametrize(("env_id", "algo"), AGENTS)
def test_each_agent_still_meets_its_stated_figures(env_id, algo):
    entry, policy = pretrained.entry(env_id, algo), pretrained.load(env_id, algo)
    check = entry["check"]
    task = registration.env_kwargs(env_id, policy.metadata["env_kwargs"])
    score_against_lqr = control_of(env_id).score_against_lqr
    measured = score_against_lqr(policy, task, check["episodes"], check["seed"])
    assert measured["success_rate"] >= check["success_rate"]
    assert measured["cost_ratio_to_lqr"] <= check["max_cost_ratio_to_lqr"]
    assert entry["figures"]["success_rate"] == 1.0  # what docs/pretrained.md states for each


def test_unknown_agents_are_one_line_errors():
    with pytest.raises(ExportError, match="no pretrained 'dqn' agent for 'Segway-v0'; shipped: Segway-v0/ppo"):
        pretrained.load("Segway-v0", "dqn")
    assert pretrained.parse("pretrained:ppo") == ("Segway-v0", "ppo")
    assert pretrained.parse("pretrained:SegwayRobust-v0/sac") == ("SegwayRobust-v0", "sac")
    assert segway_gym.pretrained is pretrained


def test_evaluate_py_scores_a_shipped_agent_without_torch():
    """pretrained:ppo runs in a process where torch cannot be imported at all."""
    code = ("import sys; sys.modules['torch'] = None; sys.modules['stable_baselines3'] = None; "
            "from segway_gym.cli.evaluate import main; "
            "sys.exit(main(['pretrained:ppo', 'lqr', '--episodes', '4', '--no-plots']))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300,
                            env={"PATH": "/usr/bin:/bin", "SDL_VIDEODRIVER": "dummy"})
    assert result.returncode == 0, result.stderr
    assert "pretrained-ppo" in result.stdout and "100%" in result.stdout


@pytest.mark.parametrize(("env_id", "algo"), AGENTS)
def test_each_agent_was_trained_with_the_packaged_config(env_id, algo):
    """A change to a hyperparameter file either retrains and reships its agent or keeps its values for it."""
    from segway_gym.rl.config import new_config
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR

    training = pretrained.entry(env_id, algo)["training"]
    variant = training.get("hyperparams")
    packaged = new_config(training["algo"], env_id, [], training["seed"], "batched", "cpu", 1,
                          HYPERPARAMS_DIR / variant if variant else None, [])["hyperparams"]
    assert packaged == training["config"]


def test_a_variant_is_named_by_the_packaged_file_it_was_trained_with(tmp_path):
    from segway_gym.rl.shipping import hyperparams_file

    assert hyperparams_file({"command": "train.py --algo ppo --seed 3"}) is None
    assert hyperparams_file({"command": "train.py --hyperparams segway_gym/hyperparams/roa/ppo.yml --seed 3"}) \
        == "roa/ppo.yml"
    outside = tmp_path / "ppo.yml"
    outside.write_text("Segway-v0: {}\n")
    with pytest.raises(ValueError, match="ship agents of packaged configurations only"):
        hyperparams_file({"command": f"train.py --hyperparams {outside}"})


@pytest.mark.slow
def test_shipping_refuses_before_it_writes_anything(tmp_path):
    """A bad name, or a run trained from a file outside the package, leaves segway_gym/pretrained as it was."""
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR
    from segway_gym.rl.shipping import ship

    outside = tmp_path / "ppo.yml"
    outside.write_text((HYPERPARAMS_DIR / "ppo.yml").read_text())
    result = subprocess.run([sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--hyperparams", str(outside),
                             "--timesteps", "512", "--n-envs", "2", "--eval-freq", "512", "--eval-episodes", "2",
                             "--out", str(tmp_path / "run"), "--no-progress", "--set", "n_steps:256",
                             "batch_size:256"], capture_output=True, text=True, cwd=ROOT, timeout=240)
    assert result.returncode == 0, result.stderr
    before = {path: path.read_bytes() for path in pretrained.HERE.rglob("*") if path.is_file()
              and "__pycache__" not in path.parts}
    with pytest.raises(ValueError, match="ship agents of packaged configurations only"):
        ship(tmp_path / "run" / "best_model.zip", name="ppo-outside")
    with pytest.raises(ValueError, match="name must be letters, digits"):
        ship(tmp_path / "run" / "best_model.zip", name="../escape")
    after = {path: path.read_bytes() for path in pretrained.HERE.rglob("*") if path.is_file()
             and "__pycache__" not in path.parts}
    assert after == before
