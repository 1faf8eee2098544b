"""Where the two-wheeled batch's time goes: each part of TwoWheelVectorEnv.step, beside CartPoleVectorEnv's step.

    python bench/profile_two_wheel.py [--num-envs 4096] [--steps 300] [--rounds 2] [--backend numba]

The batch steps with the small constant action of bench_two_wheel.py (envs fall and restart, about 63
a step at N = 4096), and each part is timed in the env's own calls: the two compiled passes (the
mechanics; the rest of the step with the new episodes' paths), the new episodes' draws and set-up
(``_begin_episodes``, of which ``sample_episodes`` is the numpy draws), the action check and the info.
What the parts leave is the step's own numpy glue. Figures per step in microseconds, one line per
round; CartPoleVectorEnv's step is timed after each id's rounds, in the same process.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv
from profile_step import timer  # a sibling script: python bench/profile_two_wheel.py puts bench/ on the path

from segway_gym import TwoWheelVectorEnv
from segway_gym.envs.registration import TWO_WHEEL_DEFAULTS, TWO_WHEEL_ENV_IDS
from segway_gym.envs.two_wheel import vector as two_wheel_vector
from segway_gym.envs.two_wheel.task import TwoWheelTask


def profile(env_id: str, num_envs: int, steps: int, rounds: int, backend: str) -> None:
    spent: dict[str, float] = collections.defaultdict(float)
    env = TwoWheelVectorEnv(num_envs, backend=backend, **TWO_WHEEL_DEFAULTS[env_id])
    env.reset(seed=0)
    patched = [(two_wheel_vector, "validate_batch"), (TwoWheelTask, "sample_episodes")]
    if env.backend == "numba":
        from segway_gym.envs.two_wheel import kernels as two_wheel_kernels

        patched += [(two_wheel_kernels, "mechanics"), (two_wheel_kernels, "observe")]
    originals = [(owner, name, getattr(owner, name)) for owner, name in patched]
    for owner, name, function in originals:
        setattr(owner, name, timer(spent, function, name))
    for name in ("_begin_episodes", "_info"):
        setattr(env, name, timer(spent, getattr(env, name), name))
    action = np.full((num_envs, 2), 0.05, dtype=np.float32)
    try:
        for _ in range(50):  # warm-up: compile or load the kernels, let the thread count settle
            env.step(action)
        for _ in range(rounds):
            spent.clear()
            start = time.perf_counter()
            for _ in range(steps):
                env.step(action)
            total = (time.perf_counter() - start) / steps * 1e6
            parts = ", ".join(f"{label} {value / steps * 1e6:.0f}" for label, value in spent.items())
            print(f"{env_id}: {total:.0f} us per step ({env.backend}): {parts}")
    finally:
        for owner, name, function in originals:
            setattr(owner, name, function)
    cartpole = CartPoleVectorEnv(num_envs=num_envs)
    cartpole.reset(seed=0)
    push = np.ones(num_envs, dtype=np.int64)
    for _ in range(50):
        cartpole.step(push)
    start = time.perf_counter()
    for _ in range(steps):
        cartpole.step(push)
    print(f"    CartPoleVectorEnv: {(time.perf_counter() - start) / steps * 1e6:.0f} us per step")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--backend", choices=("auto", "numpy", "numba"), default="numba")
    parser.add_argument("--env", choices=TWO_WHEEL_ENV_IDS, nargs="+", default=list(TWO_WHEEL_ENV_IDS))
    args = parser.parse_args()
    for env_id in args.env:
        profile(env_id, args.num_envs, args.steps, args.rounds, args.backend)


if __name__ == "__main__":
    main()
