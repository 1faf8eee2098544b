"""How ``lqg``'s two design knobs were chosen: success and cost over a grid of model noise and bias drift.

    python bench/lqg_tuning.py [--episodes 40] [--seed 100]
    python bench/lqg_tuning.py --grid 0.3,0.03 1,0.03          # some pairs only

The Kalman filter of ``segway_gym.control.planar.estimation`` models the sensor, the motor and the pushes that a
task declares; its two knobs are what no task declares: ``model_noise`` (the std of an unmodelled torque
per step, in action units: how far the machine may be from the nominal one) and ``bias_drift`` (how fast
the filter lets the tilt bias move, rad per √s). Each pair is designed per condition, as ``lqg`` is, and
played on ``--episodes`` starts of ``--seed`` (the suite reports seed 0: other starts, other draws) in the
suite's cells where a filter matters most. Prints one row per pair: success/cost per step in each cell.
"""

from __future__ import annotations

import argparse
import itertools

from segway_gym.control.common import designed_for
from segway_gym.control.planar import evaluation, suite
from segway_gym.control.planar.estimation import lqg
from segway_gym.envs.planar.task import SegwayTask

CELLS = ("robust_default", "robust_sensor_10", "robust_sensor_30", "robust_sensor_50", "robust_machines_3_ranges",
         "sensor_noise_50_robust", "imu_noise_50_robust", "push_500_n")
GRID = tuple(itertools.product((0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 1.0), (0.003, 0.01, 0.03, 0.1)))


def pair(text: str) -> tuple[float, float]:
    model_noise, bias_drift = text.split(",")
    return float(model_noise), float(bias_drift)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--grid", type=pair, nargs="+", default=GRID, metavar="MODEL_NOISE,BIAS_DRIFT")
    args = parser.parse_args()
    conditions = suite.conditions_named(CELLS)
    starts = evaluation.start_states({}, args.episodes, args.seed)
    print("| model_noise | bias_drift | " + " | ".join(c.label for c in conditions) + " |")
    print("|---|---|" + "---|" * len(conditions))
    for model_noise, bias_drift in args.grid:
        cells = []
        for condition in conditions:
            kwargs = condition.env_kwargs_on({})
            policy = lqg(SegwayTask.from_kwargs(**designed_for(kwargs)), model_noise, bias_drift)
            metrics = evaluation.summarize(evaluation.rollout(policy, kwargs, starts, seed=args.seed))
            cells.append(f"{metrics['success_rate']:.0%}, {metrics['mean_cost']:.3f}")
        print(f"| {model_noise:g} | {bias_drift:g} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
