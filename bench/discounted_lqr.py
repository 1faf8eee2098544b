"""What discounting and shaped weights cost: the LQR gain optimal for (weights, gamma), scored on the default cost.

    python bench/discounted_lqr.py [--weights 3.0 0.28 --gammas 0.998]

The discounted problem is LQR on sqrt(gamma)·(Ad, Bd). Each gain runs on evaluate.py's 100 starts
(seed 0) and its cost per step is divided by the default, undiscounted LQR's. This is the best a
policy trained with those weights and that gamma can hope for on Segway-v0's own cost.
"""

from __future__ import annotations

import argparse

import numpy as np
import scipy.linalg

from segway_gym.control.planar import evaluation
from segway_gym.control.planar.controllers import LinearStateFeedback, lqr_design
from segway_gym.envs.planar.task import SegwayTask


def discounted_gain(design, gamma: float) -> np.ndarray:
    a, b = np.sqrt(gamma) * design.ad, np.sqrt(gamma) * design.bd
    p = scipy.linalg.solve_discrete_are(a, b, design.q, design.r)
    return np.linalg.solve(design.r + b.T @ p @ b, b.T @ p @ a).reshape(4)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", nargs=2, type=float, action="append", metavar=("POSITION", "VELOCITY"),
                        help="a pair of shaped weights (repeatable; default 0.1, 1 and 3 for both)")
    parser.add_argument("--gammas", nargs="+", type=float, default=[0.98, 0.99, 0.995, 0.998, 1.0])
    args = parser.parse_args()
    pairs = args.weights or [(w, w) for w in (0.1, 1.0, 3.0)]
    starts = evaluation.start_states({}, 100, 0)

    def cost(gain) -> float:
        return evaluation.summarize(evaluation.rollout(LinearStateFeedback(gain), {}, starts))["mean_cost"]

    reference = cost(lqr_design().gain)
    print("| position weight | velocity weight | gamma | cost / LQR on the default cost |\n|---|---|---|---|")
    for position, velocity in pairs:
        design = lqr_design(SegwayTask.from_kwargs(position_weight=position, velocity_weight=velocity))
        for gamma in args.gammas:
            print(f"| {position} | {velocity} | {gamma} | {cost(discounted_gain(design, gamma)) / reference:.3f} |")


if __name__ == "__main__":
    main()
