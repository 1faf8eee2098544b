"""How a batch computes: numpy on arrays, or numba's compiled kernels over threads; and the lazy import of a
family's kernels (numba is optional, and a module attribute would not pickle)."""

from __future__ import annotations

import importlib

from gymnasium.error import DependencyNotInstalled

from segway_gym.sim.validation import integer

BACKENDS = ("auto", "numpy", "numba")
"""A batch's ``backend`` argument: numba where installed and the batch is large enough, or either by name."""
AUTO_NUMBA_MIN_ENVS = 256
"""The batch size from which ``backend="auto"`` takes numba."""


def resolve_backend(backend: str, num_envs: int) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return backend
    try:
        import numba  # noqa: F401
    except ImportError as error:
        if backend == "numba":
            raise DependencyNotInstalled('backend="numba" needs numba: pip install "segway-gym[fast]"') from error
        return "numpy"
    return "numba" if backend == "numba" or num_envs >= AUTO_NUMBA_MIN_ENVS else "numpy"


def compute_backend(backend: str, num_threads: int | str, num_envs: int):
    """``(backend, thread chooser)`` of a batch from its ``backend`` and ``num_threads`` arguments (validated):
    "numpy" or "numba", and a :class:`~segway_gym.envs.core.threads.ThreadChooser` for numba (None for numpy)."""
    resolved = resolve_backend(backend, num_envs)
    if num_threads != "auto":
        if isinstance(num_threads, str):
            raise ValueError(f"num_threads must be 'auto' or a positive integer, got {num_threads!r}")
        num_threads = integer("num_threads", num_threads)
    if resolved == "numpy":
        return resolved, None
    from segway_gym.envs.core.threads import ThreadChooser

    return resolved, ThreadChooser(num_threads)


def kernels(module: str):
    """A family's compiled kernels module (``"segway_gym.envs.planar.kernels"``), imported on first use: numba
    is imported, and the kernels compiled or loaded from its cache, only by a batch that computes with them."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as error:
        if error.name != "numba":
            raise
        raise DependencyNotInstalled('backend="numba" needs numba: pip install "segway-gym[fast]"') from error
