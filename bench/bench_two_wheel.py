"""Env-steps/s of the two-wheeled batch (SegwayTurn-v0, SegwayPath-v0, SegwayPathRobust-v0) against
CartPoleVectorEnv and the planar batch, in one process.

    python bench/bench_two_wheel.py [--sizes 1 64 1024 4096] [--rounds 5] [--seconds 0.5]
                                    [--backend auto|numpy|numba] [--busy] [--threads N]

The envs run in alternating rounds so that machine noise hits them alike; the figures are medians over the
rounds, each ratio the median of the per-round ratios (time per env-step relative to CartPoleVectorEnv's:
higher is slower). ``--backend`` is the batches' (the planar one's too); ``--busy`` spins a process on one
core for the whole run (as ``bench_vector.py --busy``); ``--threads`` fixes numba's thread count.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics

import numpy as np
from bench_vector import rate, spin  # a sibling script: python bench/bench_two_wheel.py puts bench/ on the path
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

from segway_gym import SegwayVectorEnv, TwoWheelVectorEnv
from segway_gym.envs.registration import TWO_WHEEL_DEFAULTS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.5, help="per measurement")
    parser.add_argument("--backend", choices=("auto", "numpy", "numba"), default="auto")
    parser.add_argument("--busy", action="store_true", help="spin a process on one core during the run")
    parser.add_argument("--threads", type=int, help="numba threads for the run")
    args = parser.parse_args()
    if args.busy:
        neighbour = multiprocessing.Process(target=spin, args=(max(os.sched_getaffinity(0)),), daemon=True)
        neighbour.start()
    threads = "auto" if args.threads is None else args.threads
    batch = {"backend": args.backend, "num_threads": threads}
    print(f"{'N':>6} {'CartPole':>12} {'planar':>13} {'Turn':>12} {'Path':>12} {'Path robust':>12}   "
          f"time per step vs CartPole: planar, Turn, Path, Path robust")
    for n in args.sizes:
        envs = {"cartpole": CartPoleVectorEnv(num_envs=n), "planar": SegwayVectorEnv(n, **batch),
                "turn": TwoWheelVectorEnv(n, goal="ride", **batch), "path": TwoWheelVectorEnv(n, goal="path", **batch),
                "robust": TwoWheelVectorEnv(n, **batch, **TWO_WHEEL_DEFAULTS["SegwayPathRobust-v0"])}
        actions = {"cartpole": np.ones(n, dtype=np.int64), "planar": np.full((n, 1), 0.05, dtype=np.float32),
                   "turn": np.full((n, 2), 0.05, dtype=np.float32), "path": np.full((n, 2), 0.05, dtype=np.float32),
                   "robust": np.full((n, 2), 0.05, dtype=np.float32)}
        for env in envs.values():
            env.reset(seed=0)
        results = {name: [] for name in envs}
        for _ in range(args.rounds):
            for name, env in envs.items():
                results[name].append(rate(lambda e=env, a=actions[name]: e.step(a), n, args.seconds))
        med = {name: statistics.median(values) for name, values in results.items()}
        slower = [statistics.median(c / x for c, x in zip(results["cartpole"], results[name], strict=True))
                  for name in ("planar", "turn", "path", "robust")]
        backends = "/".join(sorted({env.backend for name, env in envs.items() if name != "cartpole"}))
        print(f"{n:>6} {med['cartpole']:>12,.0f} {med['planar']:>13,.0f} {med['turn']:>12,.0f} {med['path']:>12,.0f}"
              f" {med['robust']:>12,.0f}   {', '.join(f'{x:.1f}x' for x in slower)}  ({backends})")


if __name__ == "__main__":
    main()
