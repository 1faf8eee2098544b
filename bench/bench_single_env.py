"""Steps/s of a Segway env against CartPole-v1, both through gym.make, in one process.

    python bench/bench_single_env.py [--rounds 9] [--steps 20000] [--env SegwayRobust-v0]
    python bench/bench_single_env.py --env SegwayPath-v0   # two-wheeled: the same small torque on each wheel
    python bench/bench_single_env.py --env SegwayPath-v0 --backend numba   # its compiled step
    python bench/bench_single_env.py --env SegwayPath-v0 --backend numba --busy   # beside a busy core

Rounds alternate between the two envs so that machine noise hits both alike;
the figure to quote is the median of the per-round ratios. Both envs step with
a fixed action and reset when an episode ends, as a training loop would.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import segway_gym  # noqa: F401  (registers Segway-v0)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_vector import spin  # noqa: E402


def steps_per_second(env: gym.Env, action, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--env", default="Segway-v0", choices=segway_gym.ALL_ENV_IDS)
    parser.add_argument("--backend", choices=("python", "numba"), help="a two-wheeled env's backend argument")
    parser.add_argument("--busy", action="store_true", help="keep one core busy with a spinning process meanwhile")
    args = parser.parse_args()
    if args.busy:
        neighbour = multiprocessing.Process(target=spin, args=(max(os.sched_getaffinity(0)),), daemon=True)
        neighbour.start()

    segway = gym.make(args.env, **({} if args.backend is None else {"backend": args.backend}))
    cartpole = gym.make("CartPole-v1")
    # A small constant torque: the Segway falls and resets now and then, like CartPole does.
    segway_action = np.full(segway.action_space.shape, 0.05, dtype=np.float32)
    steps_per_second(segway, segway_action, 1000, 0)  # warm-up (and the env checker's first step)
    steps_per_second(cartpole, 1, 1000, 0)

    ratios, segway_rates, cartpole_rates = [], [], []
    for round_index in range(args.rounds):
        s = steps_per_second(segway, segway_action, args.steps, round_index)
        c = steps_per_second(cartpole, 1, args.steps, round_index)
        segway_rates.append(s)
        cartpole_rates.append(c)
        ratios.append(s / c)
        print(f"round {round_index}: {args.env} {s:9.0f} steps/s   CartPole-v1 {c:9.0f} steps/s   ratio {s / c:.2f}")
    print(
        f"median: {args.env} {statistics.median(segway_rates):.0f} steps/s, "
        f"CartPole-v1 {statistics.median(cartpole_rates):.0f} steps/s, "
        f"ratio {statistics.median(ratios):.2f}"
    )


if __name__ == "__main__":
    main()
