"""Memory soak: step SegwayVectorEnv for many env-steps and check that RSS stays flat.

    python bench/soak_vector.py [--env-steps 1e7] [--num-envs 4096]

Prints RSS (MiB) at intervals and the growth between the first and the last
quarter; exits 1 if RSS grew by more than --max-growth-mib.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from segway_gym import SegwayVectorEnv
from segway_gym.control.planar import controllers


def rss_mib() -> float:
    with open(f"/proc/{os.getpid()}/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def soak(env_steps: int, num_envs: int, samples: int = 20) -> list[float]:
    env = SegwayVectorEnv(num_envs=num_envs, max_episode_steps=500)
    obs, _ = env.reset(seed=0)
    policy = controllers.lqr(env.task)
    noise = np.random.default_rng(0)
    steps = max(1, env_steps // num_envs)
    every = max(1, steps // samples)
    readings = []
    for t in range(steps):
        actions = policy(obs) + noise.uniform(-0.5, 0.5, (num_envs, 1)).astype(np.float32)
        obs, _, _, _, _ = env.step(actions)
        if t % every == 0:
            readings.append(rss_mib())
    return readings


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-steps", type=float, default=1e7)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--max-growth-mib", type=float, default=5.0)
    args = parser.parse_args()
    readings = soak(int(args.env_steps), args.num_envs)
    print("RSS MiB:", " ".join(f"{r:.1f}" for r in readings))
    quarter = max(1, len(readings) // 4)
    growth = np.mean(readings[-quarter:]) - np.mean(readings[:quarter])
    print(f"{int(args.env_steps):,} env-steps at N={args.num_envs}: RSS growth {growth:+.2f} MiB "
          f"(first to last quarter)")
    return 0 if growth <= args.max_growth_mib else 1


if __name__ == "__main__":
    raise SystemExit(main())
