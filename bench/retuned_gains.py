"""How far a retuned linear law gets where LQR falls: LQR's gains scaled component by component.

    python bench/retuned_gains.py [--episodes 60] [--seed 3] [--suite-episodes 100]
    python bench/retuned_gains.py --factors 1 0.6 0.4 0.6      # the suite of one law, no search

LQR is designed for the perfect machine; on the robustness suite's 50x sensor noise and 0.2 rad tilt bias it
balances 38% and 94% of the episodes. This searches a grid of factors on its gain K (x, phi, x_dot, phi_dot),
scoring each law on ``--episodes`` starts of ``--seed`` in those two conditions and in SegwayRobust-v0's
default, keeps the one whose worst margin over LQR's figures (38%, 94%, and 95% on the default) is largest
(then the sum of the margins), and runs the whole suite (``--suite-episodes``, seed 0: other starts than the
search's) on it beside LQR and the delay-aware LQR. The search sees neither the motor lag nor the delay.
It is the classical answer to what the trained agents of README "Robustness" must beat.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from segway_gym.control.planar import evaluation, suite
from segway_gym.control.planar.baselines import baseline
from segway_gym.control.planar.controllers import LinearStateFeedback
from segway_gym.envs.registration import ROBUST_DEFAULTS

FACTORS = ((1.0, 2.0, 3.0), (0.6, 0.8, 1.0), (0.4, 0.7, 1.0), (0.6, 0.8, 1.0))
"""The factors tried on K's x, phi, x_dot and phi_dot gains."""
BARS = (0.38, 0.94, 0.95)
"""LQR's success at 50x noise and at a 0.2 rad bias (README "Robustness"), and the robust default's goal."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--suite-episodes", type=int, default=100)
    parser.add_argument("--factors", type=float, nargs=4, help="skip the search: run the suite with K times these")
    args = parser.parse_args()
    gain = np.asarray(baseline("lqr", {}).gain, dtype=np.float64)
    cases = [c.env_kwargs_on({}) for c in suite.conditions_named(["imu_noise_50_robust", "tilt_bias_0_2_rad"])]
    cases.append(dict(ROBUST_DEFAULTS, observe_actions=0))
    starts = evaluation.start_states({}, args.episodes, args.seed)
    scored = []
    for factors in [] if args.factors else itertools.product(*FACTORS):
        law = LinearStateFeedback(gain * np.array(factors))
        success = [evaluation.summarize(evaluation.rollout(law, kwargs, starts, seed=args.seed))["success_rate"]
                   for kwargs in cases]
        margins = [s - bar for s, bar in zip(success, BARS, strict=True)]
        scored.append(((min(margins), sum(margins)), factors, success))  # the worst margin, then all of them
    scored.sort(key=lambda row: row[0], reverse=True)
    if scored:
        print("factors on K (x, phi, x_dot, phi_dot) | noise 50x | bias 0.2 rad | robust default")
    for _, factors, success in scored[:5]:
        print(factors, " | ".join(f"{s:.0%}" for s in success))
    best = tuple(args.factors) if args.factors else scored[0][1]
    result = suite.run_suite({"retuned": LinearStateFeedback(gain * np.array(best)), "lqr": "lqr",
                              "lqr_delay": "lqr_delay"}, args.suite_episodes, 0)
    print(f"\nthe suite (seed 0, {args.suite_episodes} episodes) with K x {best}: every condition where any falls")
    for label, row in result["results"].items():
        if min(m["success_rate"] for m in row.values()) < 1.0 or label == "robust default":
            print(f"{label}: " + ", ".join(f"{name} {m['success_rate']:.0%} ({m['mean_cost']:.4f}/step)"
                                           for name, m in row.items()))


if __name__ == "__main__":
    main()
