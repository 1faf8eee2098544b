"""Policies without pickle: each format equals SB3's predict, crafted files are refused, evaluate.py runs them."""

import ctypes
import io
import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import compile_c_library, run_script
from stable_baselines3 import A2C, PPO, SAC, TD3
from stable_baselines3.common.vec_env import VecNormalize

from segway_gym.export import ExportedPolicy, ExportError, load_policy, write
from segway_gym.rl.export import from_sb3
from segway_gym.rl.sb3 import SegwaySB3VecEnv
from segway_gym.rl.symmetric import MirrorActorCriticPolicy, MirrorTD3Policy, ScaledMirrorSACPolicy

TOLERANCE = 1e-5
TANH = {"activation_fn": torch.nn.Tanh}
SCALE = {"features_extractor_kwargs": {"scale": [0.2, 0.05, 0.2, 0.3]}}
OFF_POLICY = {"learning_starts": 64, "batch_size": 32, "buffer_size": 2000}
# name: (algorithm, policy, its arguments, VecNormalize?): every algorithm, plain and mirror policies, both
# normalisations, every post-processing (clip, tanh + rescale, rescale) and ReLU as well as tanh.
MODELS = {
    "ppo": (PPO, "MlpPolicy", {"n_steps": 64, "batch_size": 64}, True),
    "ppo-mirror": (PPO, MirrorActorCriticPolicy, {"n_steps": 64, "batch_size": 64, "policy_kwargs": TANH}, False),
    "a2c": (A2C, "MlpPolicy", {"n_steps": 8, "policy_kwargs": {"activation_fn": torch.nn.ReLU}}, True),
    "sac": (SAC, "MlpPolicy", OFF_POLICY, False),
    "sac-mirror": (SAC, ScaledMirrorSACPolicy, {**OFF_POLICY, "policy_kwargs": {**TANH, **SCALE}}, False),
    "td3": (TD3, "MlpPolicy", OFF_POLICY, True),
    "td3-mirror": (TD3, MirrorTD3Policy, {**OFF_POLICY, "policy_kwargs": TANH}, False),
}
FORMATS = ["numpy", ".npz", ".onnx", ".c"]


class Trained:
    """A briefly trained model, its statistics, and the SB3 reference action for observations."""

    def __init__(self, name):
        cls, policy, kwargs, normalize = MODELS[name]
        venv = SegwaySB3VecEnv(num_envs=2, seed=1)
        if normalize:
            venv = VecNormalize(venv, norm_reward=False, clip_obs=5.0)
        self.model = cls(policy, venv, seed=0, device="cpu", **kwargs)
        self.model.learn(256)
        self.vecnormalize = venv if normalize else None
        if normalize:
            venv.training = False
        self.name, self.algo = name, name.split("-")[0]

    def predict(self, obs):
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs)
        return self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)[0]


@pytest.fixture(scope="module", params=list(MODELS))
def trained(request):
    torch.set_num_threads(1)
    return Trained(request.param)


def observations(n=10_000, seed=0):
    """Random observations, to well past where balancing goes (and past VecNormalize's clip)."""
    return np.random.default_rng(seed).normal(size=(n, 4)) * [0.6, 0.4, 2.0, 4.0]


def compile_c(source: Path, actions: int = 1):
    function = compile_c_library(source).segway_policy
    pointer = ctypes.POINTER(ctypes.c_float)
    function.argtypes, function.restype = [pointer, pointer], None

    def policy(obs):
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        out = np.zeros((len(obs), actions), dtype=np.float32)
        for row, action in zip(obs, out, strict=True):
            function(row.ctypes.data_as(pointer), action.ctypes.data_as(pointer))
        return out

    return policy


def exported_as(policy: ExportedPolicy, fmt: str, folder: Path):
    if fmt == "numpy":
        return policy
    path = folder / f"policy{fmt}"
    written = write(policy, path)
    if fmt == ".c":
        assert [p.suffix for p in written] == [".c", ".h"]
        source = path.read_text()
        assert "malloc" not in source and "#include <math.h>" in source
        assert set(__import__("re").findall(r"\b([a-z]+f?)\(", source)) <= {"tanhf", "segway_policy"}
        return compile_c(path)
    return load_policy(path)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", FORMATS)
def test_export_equals_predict_on_random_observations(trained, fmt, tmp_path):
    policy = exported_as(from_sb3(trained.model, trained.vecnormalize, algo=trained.algo), fmt, tmp_path)
    obs = observations()
    expected = trained.predict(obs)
    actions = policy(obs)
    assert actions.shape == expected.shape == (len(obs), 1)
    np.testing.assert_allclose(actions, expected, rtol=0, atol=TOLERANCE)
    assert np.ptp(expected) > 1e-3  # the policy is not a constant: the comparison means something


@pytest.mark.slow
@pytest.mark.parametrize("fmt", FORMATS)
def test_export_equals_predict_along_episodes(trained, fmt, tmp_path):
    """Observations that a real closed loop visits, driven by the exported policy itself."""
    policy = exported_as(from_sb3(trained.model, trained.vecnormalize, algo=trained.algo), fmt, tmp_path)
    env = SegwaySB3VecEnv(num_envs=8, seed=5, max_episode_steps=200)
    obs = env.reset()
    for _ in range(300):
        expected = trained.predict(obs)
        actions = policy(obs)
        np.testing.assert_allclose(actions, expected, rtol=0, atol=TOLERANCE)
        obs, *_ = env.step(actions)


@pytest.mark.slow
def test_metadata_and_single_observations(trained, tmp_path):
    policy = from_sb3(trained.model, trained.vecnormalize, algo=trained.algo, env_id="Segway-v0")
    loaded = load_policy(policy.save(tmp_path / "p.npz"))
    assert loaded.metadata == json.loads(json.dumps(policy.metadata))
    obs = observations(3)
    np.testing.assert_allclose(loaded(obs[0]), loaded(obs)[0], rtol=0, atol=1e-6)  # BLAS: one row or many
    assert loaded(obs[0]).shape == (1,)
    expected = {"ppo": "clip", "a2c": "clip", "sac": "tanh_rescale", "td3": "rescale"}[trained.algo]
    assert loaded.metadata["postprocess"] == expected
    if trained.name.endswith("mirror"):  # odd policies stay odd: exactly zero at the upright at rest
        assert loaded(np.zeros(4))[0] == 0.0


# Safe loaders -------------------------------------------------------------------------------------------------

class Exploit:
    def __reduce__(self):
        return (Path.touch, (Path("/tmp/segway_gym_export_pwned"),))


def test_a_pickle_inside_an_npz_is_refused_and_never_run(tmp_path):
    marker = Path("/tmp/segway_gym_export_pwned")
    marker.unlink(missing_ok=True)
    path = tmp_path / "evil.npz"
    np.savez(path, metadata=np.array(json.dumps({"format": "segway-gym-policy"})),
             obs_offset=np.array([Exploit()], dtype=object))
    with pytest.raises(ExportError, match="not a readable exported policy"):
        load_policy(path)
    assert not marker.exists()


@pytest.fixture
def good(tmp_path):
    policy = ExportedPolicy.from_layers([("linear", np.ones((8, 4)), np.zeros(8)), ("tanh",),
                                         ("linear", np.ones((1, 8)), None)],
                                        offset=np.zeros(4), scale=np.ones(4), low=[-1.0], high=[1.0])
    return policy


@pytest.mark.parametrize(("change", "message"), [
    (lambda a, m: m.update(format="other"), "not a segway-gym-policy"),
    (lambda a, m: m.update(version=99), "version 99"),
    (lambda a, m: m["layers"].append({"op": "exec", "code": "import os"}), "op must be one of"),
    (lambda a, m: a.update({"layer0.weight": np.ones((8, 5))}), r"shape \(out, 4\)"),
    (lambda a, m: a.update({"layer2.weight": np.ones((2, 8))}), "2 outputs for 1 actions"),
    (lambda a, m: a.update({"obs_scale": np.array([1.0, 0.0, 1.0, 1.0])}), "obs_scale must be positive"),
    (lambda a, m: a.update({"obs_offset": np.array([np.nan, 0, 0, 0])}), "finite floats"),
    (lambda a, m: a.update({"obs_offset": np.array(["a", "b", "c", "d"])}), "finite floats"),
    (lambda a, m: m.update(postprocess="eval"), "postprocess must be one of"),
    (lambda a, m: m.update(obs_clip=-1), "obs_clip"),
    (lambda a, m: a.pop("layer0.bias"), "a bias of shape"),
])
def test_crafted_files_are_refused_before_anything_runs(good, tmp_path, change, message):
    arrays, meta = dict(good.arrays), json.loads(json.dumps(good.metadata))
    change(arrays, meta)
    path = tmp_path / "crafted.npz"
    np.savez(path, metadata=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(ExportError, match=message):
        load_policy(path)


@pytest.mark.parametrize(("name", "content", "message"), [
    ("x.npz", b"not a zip", "not a readable exported policy"),
    ("x.onnx", b"\x08\x07garbage", "not a readable ONNX model"),
    ("x.zip", b"", "load from .npz or .onnx"),
    ("missing.npz", None, "no such policy file"),
])
def test_damaged_files_are_one_line_errors(tmp_path, name, content, message):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ExportError, match=message):
        load_policy(path)


def test_a_truncated_a_deeply_nested_and_a_lying_npz_are_one_line_refusals(good, tmp_path):
    whole = tmp_path / "good.npz"
    good.save(whole)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(ExportError, match="not a readable exported policy"):
        load_policy(truncated)
    nested = tmp_path / "nested.npz"
    np.savez(nested, metadata=np.array("[" * 200_000 + "]" * 200_000), **good.arrays)
    with pytest.raises(ExportError, match="nested too deep"):
        load_policy(nested)
    # A header that claims a (1e12, 4) float64 array over a few bytes: 32 TB numpy would try to allocate.
    lying = tmp_path / "lying.npz"
    with zipfile.ZipFile(whole) as source, zipfile.ZipFile(lying, "w") as target:
        for info in source.infolist():
            content = source.read(info)
            if info.filename == "obs_offset.npy":
                header = io.BytesIO()
                np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                             "shape": (10**12, 4)})
                content = header.getvalue() + content[-32:]  # the magic, the lying header, 32 bytes of data
            target.writestr(info, content)
    with pytest.raises(ExportError, match=r"claims shape \(1000000000000, 4\)"):
        load_policy(lying)


def test_any_file_name_gives_valid_c_and_two_named_exports_link_into_one_program(good, tmp_path):
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    flags = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]
    for name in ("1st.c", "my-policy v2.c", "ünïcode.c"):
        source, header = write(good, tmp_path / name)
        assert "#ifndef SEGWAY_" in header.read_text()
        subprocess.run([compiler, *flags, "-c", "-o", str(tmp_path / "x.o"), str(source)], check=True)
    left, _ = write(good, tmp_path / "left.c", c_name="left_policy")
    right, _ = write(good, tmp_path / "right.c", c_name="right_policy")
    main = tmp_path / "main.c"
    main.write_text('#include <stdio.h>\n#include "left.h"\n#include "right.h"\n'
                    "int main(void) { float obs[LEFT_POLICY_OBS_SIZE] = {0.1f, 0.0f, 0.0f, 0.0f}, a, b;\n"
                    '  left_policy(obs, &a); right_policy(obs, &b); printf("%.6f %.6f\\n", a, b); return 0; }\n')
    program = tmp_path / "both"
    subprocess.run([compiler, *flags, "-o", str(program), str(main), str(left), str(right), "-lm"], check=True)
    printed = [float(v) for v in subprocess.run([str(program)], capture_output=True, text=True,
                                                check=True).stdout.split()]
    expected = float(good(np.array([0.1, 0.0, 0.0, 0.0]))[0])
    assert printed == pytest.approx([expected, expected], abs=1e-6)
    for bad in ("1st", "int", "_x", "a-b"):
        with pytest.raises(ExportError, match="--c-name must be a C identifier"):
            write(good, tmp_path / "bad.c", c_name=bad)
    for clashing in ("tanhf", "exp", "obs_offset", "layer0_weight", "filter_gain", "layer0"):  # layer0_step too
        with pytest.raises(ExportError, match=f"--c-name '{clashing}' clashes with"):
            write(good, tmp_path / "bad.c", c_name=clashing)
    # Two exports of one file name in two folders, told apart by their names alone: their headers include together.
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
        write(good, tmp_path / side / "policy.c", c_name=f"{side}_policy")
    assert "#ifndef LEFT_POLICY_H" in (tmp_path / "left" / "policy.h").read_text()
    both = tmp_path / "both.c"
    both.write_text('#include "left/policy.h"\n#include "right/policy.h"\n'
                    "int main(void) { float obs[RIGHT_POLICY_OBS_SIZE] = {0}, a; left_policy(obs, &a);"
                    " right_policy(obs, &a); return a > 2.0f; }\n")
    subprocess.run([compiler, *flags, "-I", str(tmp_path), "-o", str(tmp_path / "both"), str(both),
                    str(tmp_path / "left" / "policy.c"), str(tmp_path / "right" / "policy.c"), "-lm"], check=True)
    with pytest.raises(ExportError, match="not a .c file"):
        write(good, tmp_path / "p.npz", c_name="left_policy")


def test_unexportable_parts_are_named():
    model = PPO("MlpPolicy", SegwaySB3VecEnv(num_envs=1), device="cpu",
                policy_kwargs={"activation_fn": torch.nn.GELU})
    with pytest.raises(ExportError, match="GELU cannot be exported"):
        from_sb3(model)


# The command line ----------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_export_py_writes_each_format_and_evaluate_py_gives_the_same_table(normalized_ppo_run, tmp_path):
    model = normalized_ppo_run / "model.zip"
    for suffix in (".onnx", ".npz", ".c"):
        result = run_script("export.py", str(model), "--out", str(tmp_path / f"policy{suffix}"))
        assert result.returncode == 0, result.stderr
        assert "wrote" in result.stdout
    assert (tmp_path / "policy.h").is_file()
    exported = load_policy(tmp_path / "policy.npz")
    assert exported.metadata["env_kwargs"] == {"tilt_limit": 0.5} and exported.metadata["algo"] == "ppo"
    tables = {}
    for name, spec in (("zip", model), ("npz", tmp_path / "policy.npz"), ("onnx", tmp_path / "policy.onnx")):
        out = tmp_path / f"eval-{name}"
        result = run_script("evaluate.py", str(spec), "lqr", "--episodes", "5", "--no-plots",
                        "--out", str(out))
        assert result.returncode == 0, result.stderr
        tables[name] = json.loads((out / "results.json").read_text())
    rows = {name: next(iter(table["policies"].values())) for name, table in tables.items()}
    for name in ("npz", "onnx"):
        assert tables[name]["env_kwargs"] == tables["zip"]["env_kwargs"]  # the model's own task
        for key, value in rows["zip"].items():
            assert rows[name][key] == pytest.approx(value, rel=1e-4, abs=1e-6, nan_ok=True), (name, key)


@pytest.mark.parametrize(("args", "message"), [
    (["--out", "policy.txt"], "suffix names the format"),
    (["--out", "policy.onnx", "--algo", "sac"], "saved by PPO, not SAC"),
])
@pytest.mark.slow
def test_export_py_refuses_in_one_line(normalized_ppo_run, tmp_path, args, message):
    args = [str(tmp_path / a) if a.startswith("policy") else a for a in args]
    result = run_script("export.py", str(normalized_ppo_run / "model.zip"), *args)
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.parametrize("command, column", [("position", 0), ("velocity", 2)])
def test_error_coordinates_export_and_hold_every_command_exactly(command, column, tmp_path):
    """ErrorObservation folds into the first layer; at any held command (upright, at the target or the speed)
    the odd actor's torque is exactly zero, whatever the command."""
    from segway_gym.envs.registration import env_kwargs
    from segway_gym.rl.symmetric import ErrorObservation

    torch.set_num_threads(1)
    task = env_kwargs("SegwayGoto-v0" if command == "position" else "SegwayVelocity-v0")
    venv = SegwaySB3VecEnv(num_envs=2, seed=1, **task)
    scale = [1.0e9 if command == "velocity" else 1.0, 1.0, 1.0, 1.0]
    kwargs = {**TANH, "features_extractor_class": ErrorObservation,
              "features_extractor_kwargs": {"command": command, "scale": scale}}
    model = PPO(MirrorActorCriticPolicy, venv, seed=0, device="cpu", n_steps=64, batch_size=64, policy_kwargs=kwargs)
    model.learn(256)
    obs = np.random.default_rng(0).normal(size=(2000, 5)) * [0.6, 0.4, 2.0, 4.0, 1.0]
    expected = model.predict(obs.astype(np.float32), deterministic=True)[0]
    for fmt in (".npz", ".onnx"):
        policy = exported_as(from_sb3(model, algo="ppo"), fmt, tmp_path / "not" / "there")  # write makes it
        np.testing.assert_allclose(policy(obs), expected, rtol=0, atol=TOLERANCE)
    held = np.zeros((5, 5))
    held[:, 4] = held[:, column] = [-1.5, -0.5, 0.3, 1.0, 1.5]
    if command == "velocity":
        held[:, 0] = [0.0, 3.0, -7.0, 12.0, 15.0]  # anywhere on the open path
    np.testing.assert_allclose(model.predict(held.astype(np.float32), deterministic=True)[0], 0.0, atol=1e-6)
    with pytest.raises(ValueError, match="command in observation column 4"):
        ErrorObservation(venv.observation_space.__class__(-1, 1, (4,)), "position")


@pytest.mark.slow  # a command, end to end
def test_export_names_a_missing_model_and_evaluate_keeps_the_suffixes_that_tell_two_files_apart(tmp_path):
    from segway_gym import pretrained

    missing = run_script("export.py", tmp_path / "nowhere.zip", "--out", tmp_path / "p.npz")
    assert missing.returncode == 2 and "no such model file" in missing.stderr and "--algo" not in missing.stderr
    policy = pretrained.load("Segway-v0", "ppo")
    write(policy, tmp_path / "X.npz")
    write(policy, tmp_path / "X.onnx")
    result = run_script("evaluate.py", tmp_path / "X.onnx", tmp_path / "X.npz", "--episodes", "2", "--out",
                        tmp_path / "eval", "--no-plots")
    assert result.returncode == 0, result.stderr
    names = list(json.loads((tmp_path / "eval" / "results.json").read_text())["policies"])
    assert names == ["X.onnx", "X.npz"]
