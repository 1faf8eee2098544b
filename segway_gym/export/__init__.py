"""Policies without pickle: exported policies as arrays (.npz), ONNX graphs (.onnx) and C99 sources (.c).

This layer needs numpy alone (and the ``export`` extra for ONNX); turning an SB3
model into an :class:`ExportedPolicy` is :func:`segway_gym.rl.export.from_sb3`.
"""

from __future__ import annotations

from pathlib import Path

from segway_gym.export.history import FrameStacked, Recurrent, with_memory
from segway_gym.export.policy import ExportedPolicy, ExportError

SUFFIXES = (".npz", ".onnx", ".c")
"""The formats ``export.py --out FILE`` writes, by suffix."""
LOADABLE = (".npz", ".onnx")
"""The formats that load back as policies (:func:`load_policy`)."""


def write(policy: ExportedPolicy, path: str | Path, c_name: str | None = None) -> list[Path]:
    """Write ``policy`` in the format the suffix of ``path`` names (making its folder if need be); returns the
    files written. ``c_name`` names the C export's function (default ``segway_policy``)."""
    path = Path(path)
    if c_name is not None and path.suffix != ".c":
        raise ExportError(f"--c-name names the C export's function; {path} is not a .c file")
    if path.suffix in SUFFIXES:
        path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".npz":
        return [policy.save(path)]
    if path.suffix == ".onnx":
        from segway_gym.export.onnx_file import write_onnx

        return [write_onnx(policy, path)]
    if path.suffix == ".c":
        from segway_gym.export.c_source import FUNCTION, write_c

        return list(write_c(policy, path, c_name or FUNCTION))
    raise ExportError(f"{path}: the suffix names the format: one of {', '.join(SUFFIXES)}")


def load_policy(path: str | Path):
    """A batch policy from an exported ``.npz`` (numpy) or ``.onnx`` (onnxruntime) file; ExportError otherwise.
    A policy of stacked observations comes in its :class:`~segway_gym.export.history.FrameStacked` shell, a
    recurrent one in its :class:`~segway_gym.export.history.Recurrent` shell (the state kept per episode)."""
    path = Path(path)
    if not path.is_file():
        raise ExportError(f"{path}: no such policy file")
    if path.suffix == ".npz":
        return with_memory(ExportedPolicy.load(path))
    if path.suffix == ".onnx":
        from segway_gym.export.onnx_file import OnnxPolicy

        return with_memory(OnnxPolicy(path))
    raise ExportError(f"{path}: exported policies load from {' or '.join(LOADABLE)} files")


__all__ = ["ExportedPolicy", "ExportError", "FrameStacked", "Recurrent", "write", "load_policy", "SUFFIXES", "LOADABLE"]
