"""What the tests share: a screen-less, deterministic set-up, the runners of the commands, and trained runs.

Tests marked ``slow`` (training runs, PostgreSQL, RL Zoo, trajectory optimisation,
killed subprocesses, the wheel) are left out by ``make test-fast``; ``make test``
(what CI runs) runs everything.
"""

import os
import subprocess
import sys
from pathlib import Path

# Rendering tests run without a screen.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

# CI runs the same examples every time (HYPOTHESIS_PROFILE=ci, set by .ci/run); local runs keep exploring,
# and every falsifying example found so far is kept as an explicit @example.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))

ROOT = Path(__file__).resolve().parent.parent
"""The checkout: its top-level scripts (train.py, evaluate.py, tune.py, export.py) are what the tests run."""
ENV = {"SDL_VIDEODRIVER": "dummy", "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
"""A command's whole environment: no screen, one OpenMP thread, nothing of the caller's."""
QUIET_ENV = {**ENV, "PYTHONWARNINGS": "ignore"}
"""The same, for tests that read a command's stderr line by line and want no library's warnings in it."""


def run_script(script: str, *args, timeout: float = 300, env: dict = ENV, cwd: Path = ROOT, **popen):
    """``python <checkout>/<script> ARGS`` in a fresh process, its output captured (a CompletedProcess); ``popen``
    goes to subprocess.run (a ``preexec_fn`` that sets limits, say)."""
    return subprocess.run([sys.executable, str(ROOT / script), *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=timeout, **popen)


def start_script(script: str, *args, env: dict = ENV) -> subprocess.Popen:
    """The same, started in the background (to signal or kill it), with pipes for its output."""
    return subprocess.Popen([sys.executable, str(ROOT / script), *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_code(code: str, timeout: float = 300, env: dict | None = None, cwd: Path = ROOT):
    """``python -c CODE`` in a fresh process (the caller's environment unless ``env``), its output captured."""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=timeout)


FAST_EVALUATION = ["--eval-freq", "1000", "--eval-episodes", "3", "--no-progress"]


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """A finished 2048-step PPO run (reward normalised, observations raw): (its folder, train.py's output)."""
    out = tmp_path_factory.mktemp("runs") / "ppo"
    result = run_script("train.py", "--algo", "ppo", "--timesteps", "2048", "--n-envs", "4", "--out", out,
                        "--set", "n_steps:256", "batch_size:256", "checkpoint_freq:1024",
                        "normalize:{norm_obs: false, norm_reward: true}", *FAST_EVALUATION, timeout=240)
    assert result.returncode == 0, result.stderr
    return out, result


@pytest.fixture(scope="module")
def normalized_ppo_run(tmp_path_factory):
    """A finished 1024-step PPO run of a plain MLP on VecNormalize'd observations: its folder."""
    out = tmp_path_factory.mktemp("export") / "ppo"
    result = run_script("train.py", "--algo", "ppo", "--timesteps", "1024", "--n-envs", "4", "--set", "n_steps:256",
                        "batch_size:256", "normalize:true", "policy:MlpPolicy", "--eval-freq", "1024",
                        "--eval-episodes", "2", "--no-progress", "--env-kwargs", "tilt_limit:0.5", "--out", out)
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(autouse=True, scope="session")
def sb3_log_folder(tmp_path_factory):
    """SB3 makes a folder in the system temp dir for every model built without a log folder of its own
    (``stable_baselines3.common.logger.configure``); the tests' go in pytest's temp dir instead."""
    previous = os.environ.get("SB3_LOGDIR")
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3-logs"))
    yield
    if previous is None:
        del os.environ["SB3_LOGDIR"]
    else:
        os.environ["SB3_LOGDIR"] = previous


def train_resume_export_evaluate(tmp_path: Path, *train_args: str) -> tuple[Path, dict]:
    """A short train.py run of ``train_args``, resumed, exported to the three formats and evaluated with its two
    loadable exports: (run folder, the evaluation's rows by policy), each step checked to succeed."""
    out = tmp_path / "run"
    first = run_script("train.py", *train_args, "--out", str(out), "--no-progress")
    assert first.returncode == 0, first.stderr
    resumed = run_script("train.py", "--resume", str(out), "--timesteps", "3072", "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    for suffix in (".npz", ".onnx", ".c"):
        result = run_script("export.py", str(out / "best_model.zip"), "--out", str(tmp_path / f"policy{suffix}"))
        assert result.returncode == 0, result.stderr
    evaluated = run_script("evaluate.py", str(out / "best_model.zip"), str(tmp_path / "policy.npz"),
                           str(tmp_path / "policy.onnx"), "--episodes", "6", "--out", str(tmp_path / "eval"),
                           "--no-plots")
    assert evaluated.returncode == 0, evaluated.stderr
    import json

    return out, json.loads((tmp_path / "eval" / "results.json").read_text())["policies"]


def train_refuses_in_one_line(tmp_path: Path, message: str, *train_args: str) -> None:
    """train.py with ``train_args`` (a 64-step run into ``tmp_path / "run"``) fails with a one-line error holding
    ``message``, before it makes the run folder."""
    result = run_script("train.py", *train_args, "--out", str(tmp_path / "run"), "--timesteps", "64")
    assert result.returncode == 2 and message in result.stderr and len(result.stderr.strip().splitlines()) == 1, \
        result.stderr
    assert not (tmp_path / "run").exists()


def compile_c_library(source: Path):
    """The ctypes library of a C export, compiled as strictly as the export tests compile it (skips without a C
    compiler)."""
    import ctypes
    import shutil

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    library = source.with_suffix(".so")
    subprocess.run([compiler, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-shared", "-fPIC",
                    "-o", str(library), str(source), "-lm"], check=True, capture_output=True)
    return ctypes.CDLL(str(library))


def step_backends_alike(envs, action) -> np.ndarray:
    """Step a numpy batch and a numba batch (``envs``) with one ``action`` and check they agree: states and
    rewards to 1e-12, observations to float32's rounding, the same ends, every info key (drawn machines
    exactly). Returns the envs that ended."""
    (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = (env.step(action) for env in envs)
    np.testing.assert_allclose(envs[0].state, envs[1].state, rtol=0, atol=1e-12)
    np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(te1, te2)
    np.testing.assert_array_equal(tr1, tr2)
    assert set(i1) == set(i2)
    for key in i1:
        if key == "params":
            for field in i1[key]:
                np.testing.assert_array_equal(i1[key][field], i2[key][field])
        else:
            np.testing.assert_allclose(i1[key], i2[key], rtol=1e-12, atol=1e-9, err_msg=key)
    return te1 | tr1


def pytest_collection_modifyitems(config, items):
    """The tests that compile numba kernels run on one xdist worker (``--dist loadgroup``, as make test runs
    them): each kernel variant then compiles once per run and the other worker loads it from numba's cache,
    where two workers compiling the same variants side by side cost 10-40 s each, twice."""
    for item in items:
        if "numba" in item.nodeid or "compiled" in item.name:
            item.add_marker(pytest.mark.xdist_group("numba"))
