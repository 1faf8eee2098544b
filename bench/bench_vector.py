"""Env-steps/s of SegwayVectorEnv against CartPoleVectorEnv, the bare RK4 kernel and the robust env.

    python bench/bench_vector.py [--sizes 1 64 1024 4096 16384] [--backend auto] [--rounds 5] [--seconds 0.5]
                                 [--busy] [--threads N]

For each N, the four run in alternating rounds in this one process; the
figures are medians over the rounds, and each ratio is the median of the
per-round ratios. "kernel" is the bare physics of the backend the env uses at
that N (physics.integrate compiled in a parallel loop, or on numpy arrays): no
actions, rewards, termination or resets. "robust" is the same batch with every
disturbance of SegwayRobust-v0 on (machines, sensor noise, bias, encoder,
motor lag, delay, torque noise, pushes, the last action observed).

--busy starts a process that spins on one core for the whole run, the way a
second training run or the test suite would sit beside a user's job; the
figures then show what the batch keeps when one core is taken. --threads fixes
the envs' numba thread count (``num_threads``) and the bare kernel's (default:
the env's own choice, and all cores for the kernel).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import time

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

from segway_gym import ROBUST_DEFAULTS, SegwayParams, SegwayVectorEnv
from segway_gym.sim import physics


def rate(step, n: int, seconds: float) -> float:
    step()  # warm-up
    count, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        step()
        count += 1
    return count * n / elapsed


def spin(core: int) -> None:
    """Keep one core busy: pinned to it, a pure-Python loop."""
    os.sched_setaffinity(0, {core})
    while True:
        pass


def bare_kernel(backend: str, n: int, rng: np.random.Generator):
    """The bare RK4 step of the backend over n states, as a no-argument callable."""
    state = rng.uniform(-0.1, 0.1, (4, n))
    torque = rng.uniform(-10, 10, n)
    params = physics.model(SegwayParams())
    if backend == "numpy":
        rows = tuple(state)
        return lambda: physics.integrate(rows, torque, 0.01, 1, params, np.sin, np.cos)
    import numba

    from segway_gym.envs.planar import kernels

    step, sin, cos = kernels.integrate, kernels.sin, kernels.cos  # the env kernel's own physics, inlined

    @numba.njit(parallel=True, fastmath={"contract"})
    def integrate(state, torque, params):
        for i in numba.prange(state.shape[1]):
            s = step((state[0, i], state[1, i], state[2, i], state[3, i]), torque[i], 0.01, 1, params, sin, cos, 0.0)
            state[0, i] = s[0]  # row by row, as kernels.step writes them
            state[1, i] = s[1]
            state[2, i] = s[2]
            state[3, i] = s[3]

    return lambda: integrate(state, torque, params)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096, 16384])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.5, help="per measurement")
    parser.add_argument("--backend", choices=("auto", "numpy", "numba"), default="auto")
    parser.add_argument("--busy", action="store_true", help="spin a process on one core during the run")
    parser.add_argument("--threads", type=int, help="numba threads for the run")
    args = parser.parse_args()
    if args.threads is not None:
        import numba

        numba.set_num_threads(args.threads)
    neighbour = None
    if args.busy:
        neighbour = multiprocessing.Process(target=spin, args=(max(os.sched_getaffinity(0)),), daemon=True)
        neighbour.start()
    try:
        run(args)
    finally:
        if neighbour is not None:
            neighbour.terminate()


def run(args) -> None:
    print(f"{'N':>6} {'backend':>8} {'Segway step/s':>14} {'CartPole step/s':>16} {'kernel step/s':>14} "
          f"{'robust step/s':>14} {'vs CartPole':>12} {'vs kernel':>10} {'robust/nominal':>15}")
    for n in args.sizes:
        threads = {} if args.threads is None else {"num_threads": args.threads}
        segway = SegwayVectorEnv(num_envs=n, backend=args.backend, **threads)
        segway.reset(seed=0)
        robust = SegwayVectorEnv(num_envs=n, backend=args.backend, **threads, **ROBUST_DEFAULTS)
        robust.reset(seed=0)
        cartpole = CartPoleVectorEnv(num_envs=n)
        cartpole.reset(seed=0)
        rng = np.random.default_rng(0)
        segway_actions = rng.uniform(-0.05, 0.05, (n, 1)).astype(np.float32)
        cartpole_actions = rng.integers(0, 2, n)
        kernel = bare_kernel(segway.backend, n, rng)
        steps = {"segway": lambda s=segway, a=segway_actions: s.step(a),
                 "cartpole": lambda c=cartpole, a=cartpole_actions: c.step(a),
                 "kernel": kernel,
                 "robust": lambda s=robust, a=segway_actions: s.step(a)}
        results = {name: [] for name in steps}
        for _ in range(args.rounds):
            for name, step in steps.items():
                results[name].append(rate(step, n, args.seconds))

        def ratio(a: str, b: str, results=results) -> float:
            return statistics.median(x / y for x, y in zip(results[a], results[b], strict=True))

        med = {k: statistics.median(v) for k, v in results.items()}
        if os.environ.get("BENCH_DEBUG"):
            for label, env in (("nominal", segway), ("robust", robust)):
                chooser = env._threads
                if chooser is not None:
                    print(f"  [{label}] threads {chooser.current}, averages (us) "
                          f"{ {c: round(t * 1e6) for c, t in chooser.average.items()} }")
        print(f"{n:>6} {segway.backend:>8} {med['segway']:>14,.0f} {med['cartpole']:>16,.0f} {med['kernel']:>14,.0f} "
              f"{med['robust']:>14,.0f} {ratio('segway', 'cartpole'):>12.2f} {ratio('segway', 'kernel'):>10.2f} "
              f"{ratio('robust', 'segway'):>15.2f}")


if __name__ == "__main__":
    main()
