"""How a run's periodic checkpoints do on some cells of the robustness suite: does a better choice of model exist?

    python bench/checkpoint_cells.py runs/filtered-4 [--episodes 100] [--seed 100] [--cells KEY ...]

Every ``checkpoints/checkpoint_N_steps.zip`` of a train.py run on a planar env, loaded as
``segway-gym evaluate`` loads it (pickle-free; a filtered run behind a filter designed per
condition), is played on ``--episodes`` starts of ``--seed`` in each cell (default: the three 50×
noise cells, the motor lag and delay cells and the robust default). Use a seed the reported tables
do not (they use 0), so that picking a checkpoint here is not tuning on them. Prints a row per
checkpoint: success in each cell, and the robust default's cost per step.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from segway_gym.control.planar import suite
from segway_gym.envs import registration
from segway_gym.rl import models

CELLS = ("sensor_noise_50_robust", "robust_sensor_50", "imu_noise_50_robust", "motor_lag_0_15_s", "delay_8_steps",
         "robust_default")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a train.py run folder (its checkpoints/ are read)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--cells", nargs="+", default=list(CELLS), help="the suite's condition keys")
    args = parser.parse_args()
    _, env_id, saved = models.model_settings(args.run / "best_model.zip", None)
    env_kwargs = registration.env_kwargs(env_id, saved)
    conditions = suite.conditions_named(args.cells)
    found = sorted((int(m.group(1)), path) for path in (args.run / "checkpoints").glob("checkpoint_*_steps.zip")
                   if (m := re.fullmatch(r"checkpoint_(\d+)_steps\.zip", path.name)))
    print("| steps | " + " | ".join(c.label for c in conditions) + " | robust default cost / step |")
    print("|---:|" + "---:|" * (len(conditions) + 1))
    for steps, path in found:
        policy = models.load_model(path, env_kwargs, env_id=env_id)
        cells = suite.run_suite({"policy": policy}, args.episodes, args.seed, suite.base_kwargs(env_kwargs),
                                conditions)["results"]
        success = [f"{cells[c.label]['policy']['success_rate']:.0%}" for c in conditions]
        default = [c for c in conditions if c.key == "robust_default"]
        cost = f"{cells[default[0].label]['policy']['mean_cost']:.5f}" if default else "–"
        print(f"| {steps:,} | " + " | ".join(success) + f" | {cost} |", flush=True)


if __name__ == "__main__":
    main()
