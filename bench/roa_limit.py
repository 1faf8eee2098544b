"""Compute the region of attraction's physical limit over evaluate.py's map, and ship it with the package.

    python bench/roa_limit.py     # the default map: writes segway_gym/control/planar/data/recovery_limit.npz
    python bench/roa_limit.py --grid 21 --out /tmp/limit.npz

For each start (phi0, phi_dot0) of the grid, with x0 = x_dot0 = 0, a trajectory
optimisation looks for a torque history that keeps the tilt and track limits and
comes to rest upright, and the env checks every plan it finds by running it (see
segway_gym/control/planar/reachability.py). Prints the fractions of the grid covered by
the limit, the linear estimate and LQR, and what the checks found.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tqdm import tqdm

from segway_gym.control.planar import reachability
from segway_gym.control.planar.evaluation import ROA_GRID, ROA_MAX_RATE, roa_axes
from segway_gym.envs.planar.task import SegwayTask


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--grid", type=int, default=ROA_GRID)
    parser.add_argument("--max-rate", type=float, default=ROA_MAX_RATE)
    parser.add_argument("--horizon", type=float, default=4.0, help="s: the time a plan has to come to rest")
    parser.add_argument("--out", type=Path, default=reachability.LIMIT_FILE)
    args = parser.parse_args()
    task = SegwayTask()
    tilts, rates = roa_axes(task, args.grid, args.max_rate)
    began = time.perf_counter()
    planner = reachability.RecoveryPlanner(task, horizon=args.horizon)
    with tqdm(desc="planning", unit="start") as bar:
        limit = reachability.recovery_limit(task, tilts, rates, planner, progress=bar.update)
    wall = time.perf_counter() - began
    limit.save(args.out)
    linear = reachability.linear_bound(task, tilts, rates)
    beyond = limit.planned & ~limit.by_lqr
    print(f"limit: {limit.fraction:.1%} of the grid proven recoverable, in {wall:.0f} s: LQR's "
          f"{limit.by_lqr.mean():.1%}, plus {int((limit.recoverable & ~limit.by_lqr).sum())} starts whose plans the "
          f"env confirmed (of {int(beyond.sum())} planned)")
    print(f"check: the planner found a plan from {limit.agreement:.1%} of the {int(limit.checked.sum())} starts "
          f"LQR balances next to its edge (known recoverable)")
    print(f"linear estimate: {linear.mean():.1%}; recoverable outside it: "
          f"{int((limit.recoverable & ~linear).sum())} starts")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
