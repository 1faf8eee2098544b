"""Where the batched step's time goes: the nominal and the robust batch, part by part.

    NUMBA_NUM_THREADS=1 python bench/profile_step.py [--num-envs 4096] [--steps 300]

Each part of SegwayVectorEnv.step is wrapped in a timer (the one compiled call
that makes the physics, the restarts, the sensor and the reward, with the
sensor's noise draws; the Gaussian draws alone; the autoreset draws; action
validation), and the batch is stepped
with a small constant action, as bench_vector.py does, so envs fall and
autoreset. The figures are per step, in microseconds. With one numba thread
they are steadier than with two.
"""

from __future__ import annotations

import argparse
import collections
import functools
import time

import numpy as np

from segway_gym import ROBUST_DEFAULTS, SegwayVectorEnv
from segway_gym.envs.planar import vector

PARTS = {"_observe": "compiled step (with the sensor's noise draws)",
         "_draw_normals": "Gaussian draws (torque and sensor)", "_begin_episodes": "autoreset draws"}


def timer(spent: dict[str, float], function, label: str):
    """``function`` wrapped to add the seconds each call takes to ``spent[label]``."""
    @functools.wraps(function)
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent[label] += time.perf_counter() - start
    return timed


def profile(num_envs: int, steps: int, **kwargs) -> tuple[float, dict[str, float]]:
    env = SegwayVectorEnv(num_envs, backend="numba", **kwargs)
    env.reset(seed=0)
    spent: dict[str, float] = collections.defaultdict(float)
    timed = functools.partial(timer, spent)
    for name, label in PARTS.items():
        setattr(env, name, timed(getattr(env, name), label))
    validate = vector.validate_batch
    vector.validate_batch = timed(validate, "action validation")
    try:
        actions = np.random.default_rng(0).uniform(-0.05, 0.05, (num_envs, 1)).astype(np.float32)
        for _ in range(20):  # warm-up: compile or load the kernels
            env.step(actions)
        spent.clear()
        start = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        total = time.perf_counter() - start
    finally:
        vector.validate_batch = validate
    return total / steps * 1e6, {label: value / steps * 1e6 for label, value in spent.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    for name, kwargs in (("nominal", {}), ("robust", ROBUST_DEFAULTS)):
        total, parts = profile(args.num_envs, args.steps, **kwargs)
        print(f"{name}: {total:.0f} us per step at N = {args.num_envs}")
        for label, value in sorted(parts.items(), key=lambda item: -item[1]):
            print(f"    {label:42s} {value:7.1f} us")


if __name__ == "__main__":
    main()
