"""The wheel as a user gets it: built, installed into a fresh virtual environment outside the checkout, used there.

With the core dependencies only (gymnasium, numpy) every registered id passes the checkers, a shipped agent
balances a whole episode, and neither torch nor SB3 is imported; with the evaluation extra, the console
command scores the shipped agent against LQR. Slow: it installs from PyPI.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT

pytestmark = pytest.mark.slow

CORE_CHECK = r"""
import sys, warnings
import gymnasium as gym
from gymnasium.utils.env_checker import check_env
import segway_gym
assert segway_gym.__file__.startswith(sys.prefix), segway_gym.__file__  # the installed wheel, not a checkout
for env_id in segway_gym.ENV_IDS:
    env = gym.make(env_id)  # with Gymnasium's passive checker
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
policy = segway_gym.pretrained.load("Segway-v0", "ppo")
env = gym.make("Segway-v0")
obs, _ = env.reset(seed=0)
for step in range(env.spec.max_episode_steps):
    obs, reward, terminated, truncated, _ = env.step(policy(obs))
    if terminated or truncated:
        break
assert truncated and not terminated, (step, terminated)
heavy = sorted(name for name in ("torch", "stable_baselines3", "scipy", "yaml") if name in sys.modules)
assert not heavy, heavy
print("core ok", len(segway_gym.ENV_IDS), step + 1)
"""


def pip(python: Path, *args: str) -> None:
    result = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *args],
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--wheel-dir", str(out),
                             str(ROOT)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    (built,) = out.glob("segway_gym-*.whl")
    return built


@pytest.fixture(scope="module")
def venv(tmp_path_factory, wheel) -> Path:
    folder = tmp_path_factory.mktemp("venv")
    assert not folder.resolve().is_relative_to(ROOT)
    subprocess.run([sys.executable, "-m", "venv", str(folder)], check=True, timeout=300)
    python = folder / "bin" / "python"
    pip(python, str(wheel))
    return python


def test_the_wheel_holds_every_file_of_the_package(wheel):
    tracked = subprocess.run(["git", "ls-files", "segway_gym"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    with zipfile.ZipFile(wheel) as archive:
        inside = set(archive.namelist())
    missing = sorted(path for path in tracked if path not in inside)
    assert not missing, f"the wheel lacks {missing}"
    # The data files the package reads at run time, by kind.
    for pattern in ("segway_gym/hyperparams/", "segway_gym/pretrained/manifest.json",
                    "segway_gym/pretrained/Segway-v0/", "segway_gym/control/planar/data/recovery_limit.npz",
                    "segway_gym/py.typed"):
        assert any(name.startswith(pattern) for name in inside), pattern
    # The license text itself, not only its SPDX name in the metadata.
    assert any(name.endswith(".dist-info/licenses/LICENSE") for name in inside), "the wheel lacks LICENSE"


def test_with_the_core_dependencies_the_envs_and_a_shipped_agent_work_without_torch(venv, tmp_path):
    result = subprocess.run([str(venv), "-c", CORE_CHECK], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.startswith("core ok")


def test_with_the_eval_extra_the_console_command_scores_the_shipped_agent(venv, wheel, tmp_path):
    pip(venv, f"{wheel}[eval]")
    command = venv.parent / "segway-gym"
    out = tmp_path / "eval"
    result = subprocess.run([str(command), "evaluate", "pretrained:ppo", "lqr", "--episodes", "10", "--out", str(out),
                             "--roa-grid", "5"], capture_output=True, text=True, cwd=tmp_path, timeout=600,
                            env={"PATH": f"{venv.parent}:/usr/bin:/bin", "SDL_VIDEODRIVER": "dummy"})
    assert result.returncode == 0, result.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    agent = results["policies"]["pretrained-ppo"]
    assert agent["success_rate"] == 1.0 and results["policies"]["lqr"]["success_rate"] == 1.0
    assert 0.9 < agent["cost_ratio_to_lqr"] < 1.5
    hint = subprocess.run([str(command), "hyperparams", "ppo"], capture_output=True, text=True, cwd=tmp_path)
    assert hint.returncode == 0 and Path(hint.stdout.strip()).is_file()
    assert Path(hint.stdout.strip()).resolve().is_relative_to(venv.parent.parent.resolve())
