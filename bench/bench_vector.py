"""Env-steps/s of SegwayVectorEnv against CartPoleVectorEnv and against the bare RK4 kernel.

    python bench/bench_vector.py [--sizes 1 64 1024 4096 16384] [--backend auto] [--rounds 5] [--seconds 0.5]

For each N, the three run in alternating rounds in this one process; the
figures are medians over the rounds. "kernel" is the bare physics of the
backend the env uses at that N (numba's compiled integrate, or
physics.integrate on numpy arrays): no actions, rewards, termination or resets.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

from segway_gym import SegwayParams, SegwayVectorEnv
from segway_gym.sim import physics


def rate(step, n: int, seconds: float) -> float:
    step()  # warm-up
    count, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        step()
        count += 1
    return count * n / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096, 16384])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.5, help="per measurement")
    parser.add_argument("--backend", choices=("auto", "numpy", "numba"), default="auto")
    args = parser.parse_args()
    params = SegwayParams()
    print(f"{'N':>6} {'backend':>8} {'Segway step/s':>14} {'CartPole step/s':>16} {'kernel step/s':>14} "
          f"{'vs CartPole':>12} {'vs kernel':>10}")
    for n in args.sizes:
        segway = SegwayVectorEnv(num_envs=n, backend=args.backend)
        segway.reset(seed=0)
        cartpole = CartPoleVectorEnv(num_envs=n)
        cartpole.reset(seed=0)
        rng = np.random.default_rng(0)
        segway_actions = rng.uniform(-0.05, 0.05, (n, 1)).astype(np.float32)
        cartpole_actions = rng.integers(0, 2, n)
        state = rng.uniform(-0.1, 0.1, (4, n))
        torque = rng.uniform(-10, 10, n)
        if segway.backend == "numba":
            from segway_gym.envs import kernels

            params_tuple = kernels.as_tuple(params, kernels.ParamsTuple)

            def kernel(state=state, torque=torque, params_tuple=params_tuple):
                kernels.integrate(state, torque, 0.01, 1, params_tuple)
        else:
            rows = tuple(state)

            def kernel(rows=rows, torque=torque):
                physics.integrate(rows, torque, 0.01, 1, params, np.sin, np.cos)

        results = {"segway": [], "cartpole": [], "kernel": []}
        for _ in range(args.rounds):
            results["segway"].append(rate(lambda s=segway, a=segway_actions: s.step(a), n, args.seconds))
            results["cartpole"].append(rate(lambda c=cartpole, a=cartpole_actions: c.step(a), n, args.seconds))
            results["kernel"].append(rate(kernel, n, args.seconds))
        ratio_cartpole = statistics.median(s / c for s, c in zip(results["segway"], results["cartpole"], strict=True))
        ratio_kernel = statistics.median(s / k for s, k in zip(results["segway"], results["kernel"], strict=True))
        med = {k: statistics.median(v) for k, v in results.items()}
        print(f"{n:>6} {segway.backend:>8} {med['segway']:>14,.0f} {med['cartpole']:>16,.0f} {med['kernel']:>14,.0f} "
              f"{ratio_cartpole:>12.2f} {ratio_kernel:>10.2f}")


if __name__ == "__main__":
    main()
