"""The command line that comes with the package: ``segway-gym COMMAND`` and ``python -m segway_gym``, and the shims."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ENV, ROOT, run_script


def segway_gym(*args, module: str = "segway_gym"):
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True, text=True, cwd=ROOT,
                          env=ENV, timeout=300)


def test_the_console_script_is_installed_with_the_package():
    script = Path(sys.executable).parent / "segway-gym"
    assert script.is_file(), "pip install -e . makes bin/segway-gym ([project.scripts] in pyproject.toml)"
    result = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and result.stdout.startswith("segway-gym ")


def test_without_a_command_it_says_what_there_is():
    bare, helped = segway_gym(), segway_gym("--help")
    assert bare.returncode == 2 and helped.returncode == 0
    for command in ("train", "evaluate", "tune", "export", "envs", "hyperparams"):
        assert f"  {command} " in helped.stdout
    unknown = segway_gym("trian")
    assert unknown.returncode == 2 and unknown.stderr.strip().splitlines() == [
        "segway-gym: error: unknown command 'trian'; the commands are train, evaluate, tune, export, envs, hyperparams"]


@pytest.mark.parametrize("command", ["train", "evaluate", "tune", "export"])
def test_each_command_has_the_help_of_its_script_under_its_own_name(command):
    result = segway_gym(command, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: segway-gym {command} ")
    shim = run_script(f"{command}.py", "--help")
    assert shim.returncode == 0 and shim.stdout.startswith(f"usage: {command}.py ")
    assert shim.stdout.split("\n", 1)[1].split("options:")[1] == result.stdout.split("\n", 1)[1].split("options:")[1]


def test_the_modules_run_too_and_a_bare_one_is_not_a_silent_success():
    for module in ("segway_gym.cli.export", "segway_gym.cli.tune", "segway_gym.cli.train", "segway_gym.cli.evaluate"):
        result = segway_gym(module=module)
        assert result.returncode == 2 and "error:" in result.stderr, (module, result.stdout, result.stderr)


def test_evaluate_runs_and_its_errors_name_the_command():
    result = segway_gym("evaluate", "lqr", "--episodes", "2", "--no-plots")
    assert result.returncode == 0, result.stderr
    assert "lqr" in result.stdout and "100%" in result.stdout
    bad = segway_gym("evaluate", "nosuch")
    assert bad.returncode == 2 and bad.stderr.startswith("segway-gym evaluate: error: unknown policy 'nosuch'")
    shim = run_script("evaluate.py", "nosuch")
    assert shim.returncode == 2 and shim.stderr.startswith("evaluate.py: error: unknown policy 'nosuch'")


def test_envs_lists_every_registered_id():
    import segway_gym as package

    result = segway_gym("envs")
    assert result.returncode == 0, result.stderr
    ids = [line.split(":")[0] for line in result.stdout.splitlines()]
    assert ids == list(package.ALL_ENV_IDS)


def test_hyperparams_gives_the_packaged_files_by_path():
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR

    one = segway_gym("hyperparams", "ppo")
    assert one.returncode == 0 and Path(one.stdout.strip()) == HYPERPARAMS_DIR / "ppo.yml"
    variant = segway_gym("hyperparams", "roa/ppo")
    assert variant.returncode == 0 and Path(variant.stdout.strip()) == HYPERPARAMS_DIR / "roa" / "ppo.yml"
    listing = segway_gym("hyperparams")
    assert listing.returncode == 0 and "sac: " in listing.stdout and "robust/ppo: " in listing.stdout
    missing = segway_gym("hyperparams", "dqn")
    assert missing.returncode == 2 and missing.stderr.startswith(
        "segway-gym hyperparams: error: no packaged hyperparameter file 'dqn'")


@pytest.mark.parametrize(("command", "hidden", "extra"), [
    (["evaluate", "lqr", "--episodes", "2", "--no-plots"], "scipy", "eval"),
    (["train", "--algo", "ppo", "--timesteps", "100"], "yaml", "train"),
    (["export", "model.zip", "--out", "policy.onnx"], "torch", "train"),
])
def test_a_missing_extra_is_named_in_one_line(command, hidden, extra, tmp_path):
    code = (f"import sys; sys.modules[{hidden!r}] = None\n"  # as if the package were not installed
            f"from segway_gym.cli import main; sys.exit(main({command!r}))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=ENV,
                            timeout=300)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        f'segway-gym {command[0]}: error: needs {hidden}, which is not installed: pip install "segway-gym[{extra}]"']
