"""Linearise policies about the upright: the action at rest and the local gain, next to LQR's.

    python bench/policy_gains.py runs/ppo/best_model.zip [more models or baselines...]

For each POLICY (a train.py model .zip, or lqr/pid): a(0), the action at the
upright at rest (nonzero: the Segway settles away from x = 0), and the gain
K = -da/ds by central differences, in action units per (m, rad, m/s, rad/s), so
a = a(0) - K·s near the upright. LQR is always printed as the reference.
"""

from __future__ import annotations

import argparse

import numpy as np

from segway_gym.envs.planar.task import STATE_NAMES
from segway_gym.policies import resolve  # evaluate.py's own reading of POLICY arguments


def linearise(policy, step: float = 1e-3) -> tuple[float, np.ndarray]:
    """(a(0), K) of ``policy`` at the zero state."""
    rest = float(np.asarray(policy(np.zeros((1, 4), np.float32))).ravel()[0])
    probes = np.concatenate([np.eye(4), -np.eye(4)]).astype(np.float32) * step
    actions = np.asarray(policy(probes), dtype=np.float64).ravel()
    return rest, -(actions[:4] - actions[4:]) / (2 * step)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policies", nargs="+", metavar="POLICY")
    args = parser.parse_args()
    # As in evaluate.py: models on the task they were trained on, LQR designed for that same task.
    _, _, resolved, _ = resolve(["lqr", *(p for p in args.policies if p != "lqr")], {}, None, seed=0)
    print(f"{'policy':>40}  {'a(0)':>8}  " + "  ".join(f"K_{n:<7}" for n in STATE_NAMES))
    for name, policy in resolved.items():
        rest, gain = linearise(policy)
        print(f"{name[-40:]:>40}  {rest:8.4f}  " + "  ".join(f"{k:9.3f}" for k in gain))


if __name__ == "__main__":
    main()
