"""Train each algorithm over several seeds, then score the best models against LQR.

    python bench/bench_training.py [--algos ppo sac] [--seeds 3 4 5] [--workers 2] [--out bench_results/training]
    python bench/bench_training.py --algos ppo --hyperparams tune/ppo/best.yml --out bench_results/ppo-tuned
    python bench/bench_training.py --env SegwayGoto-v0 --workers 2 --out bench_results/goto

Each algorithm's seeds run as a seed sweep of tune.py (one trial per seed, in
OUT/ALGO/), so --workers K trains K seeds at once, and several machines can share
the sweep (tune.py --storage). The default seeds, 3-5, are ones that no tuning
used (the packaged configurations were tuned on seeds 0-2).

For each run: the env steps and wall time until the periodic evaluation (20
fixed-seed episodes) first meets the bar (100% success, return >= 0.99 x LQR,
cost per step <= 1.5 x LQR), and the final ratios of best_model.zip to LQR on
100 fixed-seed episodes (evaluate.py). Writes training.md (the table) and
learning_curves.png (return and cost/LQR against steps, with the band over seeds
and LQR's line).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def meets_bar(row: dict) -> bool:
    return (float(row["success_rate"]) == 1.0 and float(row["return_ratio_to_lqr"]) >= 0.99
            and float(row["cost_ratio_to_lqr"]) <= 1.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["ppo", "sac"])
    parser.add_argument("--env", default="Segway-v0", help="the env id to train on (default Segway-v0)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[3, 4, 5])
    parser.add_argument("--workers", type=int, default=1, help="seeds trained at once (tune.py --workers)")
    parser.add_argument("--hyperparams", type=Path, help="hyperparameter file (one algorithm only; default: the "
                                                         "packaged one)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per run (default 1)")
    parser.add_argument("--out", type=Path, default=Path("bench_results/training"))
    parser.add_argument("--reuse", action="store_true", help="report on runs already in --out instead of retraining")
    args = parser.parse_args()
    if args.hyperparams and len(args.algos) != 1:
        parser.error("--hyperparams is one algorithm's file: give one --algos")
    from segway_gym.rl.tuning import Study, sweep_runs

    args.out.mkdir(parents=True, exist_ok=True)
    rows, curves, lqr_returns = [], {}, []
    for algo in args.algos:
        sweep = Study(algo=algo, env_id=args.env, name=f"bench-{algo}", out=args.out / algo,
                      trials=len(args.seeds), seeds=args.seeds, hyperparams_path=args.hyperparams,
                      threads=args.threads)
        if not args.reuse:
            shutil.rmtree(sweep.out, ignore_errors=True)  # this script's own output: fresh runs each time
        command = [sys.executable, str(ROOT / "tune.py"), "--algo", algo, "--env", args.env,
                   "--seeds", *map(str, args.seeds),
                   "--study", sweep.name, "--out", str(sweep.out), "--workers", str(args.workers),
                   "--threads", str(args.threads)]
        if args.hyperparams:
            command += ["--hyperparams", str(args.hyperparams)]
        subprocess.run(command, check=True)  # with --reuse, this finishes only what is missing
        run_dirs = sweep_runs(sweep)
        for seed in args.seeds:
            run_dir = run_dirs[seed]
            reuse = args.reuse and (run_dir / "eval" / "results.json").is_file()
            with open(run_dir / "evaluations.csv") as handle:
                history = list(csv.DictReader(handle))
            steps = np.array([float(r["timesteps"]) for r in history])
            returns = np.array([float(r["mean_return"]) for r in history])
            cost_ratios = np.array([float(r["cost_ratio_to_lqr"]) for r in history])
            curves.setdefault(algo, []).append((steps, returns, cost_ratios))
            # LQR's return on the same 20 evaluation starts, recovered from the logged ratio.
            lqr_returns.append(float(history[0]["mean_return"]) / float(history[0]["return_ratio_to_lqr"]))
            first = next((r for r in history if meets_bar(r)), None)
            if not reuse:
                subprocess.run([sys.executable, str(ROOT / "evaluate.py"), str(run_dir / "best_model.zip"), "lqr",
                                "--episodes", "100", "--seed", "0", "--out", str(run_dir / "eval"), "--no-plots"],
                               check=True)
            results = json.loads((run_dir / "eval" / "results.json").read_text())
            best = results["policies"]["best_model"]
            rows.append({
                "algo": algo, "seed": seed, "run_dir": str(run_dir),
                "steps_to_bar": int(first["timesteps"]) if first else None,
                "wall_s_to_bar": float(first["wall_time_s"]) if first else None,
                "steps": int(history[-1]["timesteps"]), "wall_s": float(history[-1]["wall_time_s"]),
                "success_rate": best["success_rate"], "return_ratio": best["return_ratio_to_lqr"],
                "cost_ratio": best["cost_ratio_to_lqr"],
            })
    lines = ["| algo | seed | steps to bar | wall s to bar | steps, wall s in all | success (100 ep) "
             "| return / LQR | cost / LQR |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        reached = (f"{r['steps_to_bar']:,}", f"{r['wall_s_to_bar']:.0f}") if r["steps_to_bar"] else ("not reached",) * 2
        lines.append(f"| {r['algo']} | {r['seed']} | {reached[0]} | {reached[1]} | {r['steps']:,}, {r['wall_s']:.0f} "
                     f"| {r['success_rate']:.0%} | "
                     f"{r['return_ratio']:.4f} | {r['cost_ratio']:.2f} |")
    table = "\n".join(lines)
    (args.out / "training.md").write_text(table + "\n")
    (args.out / "training.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(table)

    # Top: return, the task's own score. Bottom: cost per step over LQR's, log scale, where the
    # last percent of return (and the bar) can be seen.
    fig, axes = plt.subplots(2, len(curves), figsize=(6 * len(curves), 7.5), squeeze=False, sharex="col")
    for column, (algo, runs) in enumerate(curves.items()):
        # Only where every seed has evaluations: no extrapolation before the first or after the last.
        grid = np.linspace(max(run[0][0] for run in runs), min(run[0][-1] for run in runs), 100)
        for row, (index, label) in enumerate(((1, "evaluation return (20 fixed-seed episodes)"),
                                              (2, "cost per step / LQR's (same episodes)"))):
            ax = axes[row][column]
            values = np.array([np.interp(grid, run[0], run[index]) for run in runs])
            ax.fill_between(grid, values.min(axis=0), values.max(axis=0), alpha=0.25,
                            label=f"min–max over {len(runs)} seeds")
            ax.plot(grid, np.median(values, axis=0) if row else values.mean(axis=0),
                    label=f"{algo.upper()} {'median' if row else 'mean'}")
            if row:
                ax.set_yscale("log")
                ax.axhline(1.5, color="tab:red", linestyle=":", label="bar: 1.5 × LQR")
                ax.axhline(1.0, color="black", linestyle="--", label="LQR")
                ax.set_xlabel("env steps")
            else:
                ax.axhline(float(np.mean(lqr_returns)), color="black", linestyle="--", label="LQR (same starts)")
                named = f" ({args.hyperparams.name})" if args.hyperparams else ""
                ax.set_title(f"{algo.upper()} on {args.env}{named}")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3, which="both" if row else "major")
            ax.legend(loc="upper right" if row else "lower right")
    fig.tight_layout()
    fig.savefig(args.out / "learning_curves.png", dpi=110)
    print(f"wrote {args.out / 'training.md'} and {args.out / 'learning_curves.png'}")


if __name__ == "__main__":
    main()
