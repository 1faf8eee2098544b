"""Train each algorithm over several seeds, then score the best models against LQR.

    python bench/bench_training.py [--algos ppo sac] [--seeds 3 4 5] [--workers 2] [--out bench_results/training]
    python bench/bench_training.py --algos ppo --hyperparams tune/ppo/best.yml --out bench_results/ppo-tuned
    python bench/bench_training.py --env SegwayGoto-v0 --workers 2 --out bench_results/goto
    python bench/bench_training.py --algos ppo --hyperparams segway_gym/hyperparams/roa/ppo.yml --workers 2 \
        --out bench_results/roa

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

A configuration with ``eval_roa: true`` (hyperparams/roa/ppo.yml) measures the
region-of-attraction map at every evaluation: the table then adds the steps and
wall time until the map goal is first met (every nominal start balanced at <=
1.5 x LQR's cost, more of the map than LQR, >= 95% of the physical limit) and the
best model's map on the full evaluation, and the plot a third panel, the map's
share of the physical limit with LQR's share and the goal.

A configuration with ``eval_conditions`` (hyperparams/robust/ppo.yml) measures
those conditions of the robustness suite at every evaluation: the table then adds
the steps and wall time until the robust goal is first met (>= 95% success on
the task's own evaluation, and more success than LQR and than the delay-aware
LQR on each measured condition where that one falls), and the best
model's robustness suite (evaluate.py --suite robust, 100 episodes a condition):
its success on the task and on every condition where LQR or the delay-aware LQR
falls below 100%, beside theirs. The plot's third panel is the
mean success over the measured conditions, with the classical baselines'.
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


def meets_roa_goal(row: dict) -> bool:
    """Issue 10's goal for a run with ``eval_roa``: more of the map than LQR and >= 95% of the physical limit,
    with every nominal start balanced at <= 1.5x LQR's cost."""
    return (float(row["success_rate"]) == 1.0 and float(row["cost_ratio_to_lqr"]) <= 1.5
            and float(row["roa_ratio_to_lqr"]) > 1.0 and float(row["roa_fraction_of_limit"]) >= 0.95)


def meets_robust_goal(row: dict) -> bool:
    """Issue 10's robustness goal for a run with ``eval_conditions``: >= 95% success on the task's own starts,
    and ahead of the classical baselines (segway_gym.control.planar.suite.ahead) on every measured condition."""
    return float(row["success_rate"]) >= 0.95 and float(row["conditions_ahead"]) == 1.0


def suite_figures(results: dict, policy: str = "best_model") -> dict:
    """From evaluate.py's robust.json: the policy's success on the robust default and, for every condition where
    a classical baseline falls below 100%, (policy's success, {baseline: success}), and whether the policy is
    ahead (segway_gym.control.planar.suite.ahead) on all of those."""
    from segway_gym.control.planar.suite import ConditionCheck, ahead

    cells = results["results"]
    hard = {label: (row[policy]["success_rate"], {name: row[name]["success_rate"] for name in ConditionCheck.CLASSICAL})
            for label, row in cells.items()
            if min(row[name]["success_rate"] for name in ConditionCheck.CLASSICAL) < 1.0}
    default = cells["robust default"][policy]["success_rate"]
    return {"robust_default_success": default, "hard_conditions": hard,
            "robust_goal_met": default >= 0.95 and all(ahead(p, c) for p, c in hard.values())}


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
    rows, curves, lqr_returns, limit_fraction, classical_conditions = [], {}, [], None, []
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
            # A run with eval_roa measures the map at every evaluation; its share of the physical limit is the curve.
            with_roa = "roa_fraction_of_limit" in history[0]
            with_conditions = "conditions_success" in history[0]
            third = None  # the third panel's curve: the map's share of the limit, or the conditions' success
            if with_roa:
                third = np.array([float(r["roa_fraction_of_limit"]) for r in history])
            elif with_conditions:
                third = np.array([float(r["conditions_success"]) for r in history])
                classical_conditions.append(float(history[0]["conditions_classical_success"]))
            curves.setdefault(algo, []).append((steps, returns, cost_ratios, third))
            # LQR's return on the same 20 evaluation starts, recovered from the logged ratio.
            lqr_returns.append(float(history[0]["mean_return"]) / float(history[0]["return_ratio_to_lqr"]))
            first = next((r for r in history if meets_bar(r)), None)
            first_roa = next((r for r in history if meets_roa_goal(r)), None) if with_roa else None
            first_robust = next((r for r in history if meets_robust_goal(r)), None) if with_conditions else None
            if not reuse:  # the plots, and with them the map, only where the run measured it
                subprocess.run([sys.executable, str(ROOT / "evaluate.py"), str(run_dir / "best_model.zip"), "lqr",
                                "--episodes", "100", "--seed", "0", "--out", str(run_dir / "eval"),
                                *([] if with_roa else ["--no-plots"])], check=True)
            if with_conditions and not reuse:
                subprocess.run([sys.executable, str(ROOT / "evaluate.py"), str(run_dir / "best_model.zip"), "lqr",
                                "lqr_delay", "--env", args.env, "--suite", "robust", "--episodes", "100", "--seed",
                                "0", "--out", str(run_dir / "eval_suite")], check=True)
            results = json.loads((run_dir / "eval" / "results.json").read_text())
            best = results["policies"]["best_model"]
            if with_roa:
                limit_fraction = results["roa"]["limit_fraction"]
            rows.append({
                "algo": algo, "seed": seed, "run_dir": str(run_dir),
                "steps_to_bar": int(first["timesteps"]) if first else None,
                "wall_s_to_bar": float(first["wall_time_s"]) if first else None,
                "steps": int(history[-1]["timesteps"]), "wall_s": float(history[-1]["wall_time_s"]),
                "success_rate": best["success_rate"], "return_ratio": best["return_ratio_to_lqr"],
                "cost_ratio": best["cost_ratio_to_lqr"],
                **({"steps_to_roa_goal": int(first_roa["timesteps"]) if first_roa else None,
                    "wall_s_to_roa_goal": float(first_roa["wall_time_s"]) if first_roa else None,
                    "roa_fraction": best["roa_fraction"], "roa_fraction_of_limit": best["roa_fraction_of_limit"],
                    "lqr_roa_fraction": results["policies"]["lqr"]["roa_fraction"]} if with_roa else {}),
                **({"steps_to_robust_goal": int(first_robust["timesteps"]) if first_robust else None,
                    "wall_s_to_robust_goal": float(first_robust["wall_time_s"]) if first_robust else None,
                    **suite_figures(json.loads((run_dir / "eval_suite" / "robust.json").read_text()))}
                   if with_conditions else {}),
            })
    with_roa = any("roa_fraction" in r for r in rows)
    with_conditions = any("hard_conditions" in r for r in rows)
    heads = [(" steps, wall s to map goal | map covered | of the limit |", "---|---|---|")] if with_roa else []
    if with_conditions:
        heads.append((" steps, wall s to robust goal | robust default (suite) | where LQR falls: success "
                      "(LQR, delay-aware LQR) | robust goal met |", "---|---|---|---|"))
    lines = ["| algo | seed | steps to bar | wall s to bar | steps, wall s in all | success (100 ep) "
             "| return / LQR | cost / LQR |" + "".join(h[0] for h in heads),
             "|---|---|---|---|---|---|---|---|" + "".join(h[1] for h in heads)]
    for r in rows:
        reached = (f"{r['steps_to_bar']:,}", f"{r['wall_s_to_bar']:.0f}") if r["steps_to_bar"] else ("not reached",) * 2
        line = (f"| {r['algo']} | {r['seed']} | {reached[0]} | {reached[1]} | {r['steps']:,}, {r['wall_s']:.0f} "
                f"| {r['success_rate']:.0%} | {r['return_ratio']:.4f} | {r['cost_ratio']:.2f} |")
        if "roa_fraction" in r:
            goal = (f"{r['steps_to_roa_goal']:,}, {r['wall_s_to_roa_goal']:.0f}" if r["steps_to_roa_goal"]
                    else "not reached")
            line += f" {goal} | {r['roa_fraction']:.1%} | {r['roa_fraction_of_limit']:.1%} |"
        if "hard_conditions" in r:
            goal = (f"{r['steps_to_robust_goal']:,}, {r['wall_s_to_robust_goal']:.0f}" if r["steps_to_robust_goal"]
                    else "not reached")
            hard = "; ".join(f"{label} {p:.0%} ({c['lqr']:.0%}, {c['lqr_delay']:.0%})"
                             for label, (p, c) in r["hard_conditions"].items())
            line += (f" {goal} | {r['robust_default_success']:.0%} | {hard} | "
                     f"{'**yes**' if r['robust_goal_met'] else 'no'} |")
        lines.append(line)
    if with_roa:
        lines.append(f"\nLQR covers {rows[0]['lqr_roa_fraction']:.1%} of the map; the physical limit "
                     f"{limit_fraction:.1%}. Map goal: 100% success and cost <= 1.5x LQR on the nominal starts, "
                     f"more of the map than LQR and >= 95% of the limit; the steps to it are those of the first "
                     f"evaluation that meets it (20 nominal starts, every other point of the map), the map and "
                     f"its share of the limit are the best model's on the whole map.")
    if with_conditions:
        lines.append("\nRobust goal: >= 95% success on the task's own evaluation, and more success than LQR and than "
                     "the delay-aware LQR on each condition where that one falls below 100%; the steps to it "
                     "are those of the first evaluation that meets it (the task's 20 starts, and the measured "
                     "conditions on their own starts), the rest the best model's robustness suite (100 episodes a "
                     "condition, seed 0).")
    table = "\n".join(lines)
    (args.out / "training.md").write_text(table + "\n")
    (args.out / "training.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(table)

    # Top: return, the task's own score. Then cost per step over LQR's, log scale, where the last
    # percent of return (and the bar) can be seen; and, for eval_roa runs, the map's share of the limit.
    lqr_share = None
    if with_roa:
        # LQR's share of the limit on the same measurement as the runs' (the map's sub-grid).
        from segway_gym.control.planar.baselines import baseline
        from segway_gym.control.planar.reachability import RegionOfAttraction
        from segway_gym.envs.registration import env_kwargs

        task, lqr = env_kwargs(args.env), baseline("lqr", env_kwargs(args.env))
        lqr_share = RegionOfAttraction(task, lqr).measure(lqr)["roa_fraction_of_limit"]
    panels = 3 if with_roa or with_conditions else 2
    fig, axes = plt.subplots(panels, len(curves), figsize=(6 * len(curves), 3.75 * panels), squeeze=False,
                             sharex="col")
    for column, (algo, runs) in enumerate(curves.items()):
        # Only where every seed has evaluations: no extrapolation before the first or after the last.
        grid = np.linspace(max(run[0][0] for run in runs), min(run[0][-1] for run in runs), 100)
        panel_specs = [(1, "evaluation return (20 fixed-seed episodes)"), (2, "cost per step / LQR's (same episodes)")]
        if with_roa:
            panel_specs.append((3, "share of the physical limit's map\n(every other point, as in training)"))
        elif with_conditions:
            panel_specs.append((3, "mean success on the measured\nsuite conditions (training evaluations)"))
        for row, (index, label) in enumerate(panel_specs):
            ax = axes[row][column]
            values = np.array([np.interp(grid, run[0], run[index]) for run in runs])
            ax.fill_between(grid, values.min(axis=0), values.max(axis=0), alpha=0.25,
                            label=f"min–max over {len(runs)} seeds")
            ax.plot(grid, np.median(values, axis=0) if row else values.mean(axis=0),
                    label=f"{algo.upper()} {'median' if row else 'mean'}")
            if row == 2 and with_roa:
                ax.axhline(lqr_share, color="black", linestyle="--", label="LQR")
                ax.axhline(0.95, color="tab:red", linestyle=":", label="goal: 95% of the limit")
                ax.set_ylim(0.5, 1.0)
            elif row == 2:
                ax.axhline(float(np.mean(classical_conditions)), color="black", linestyle="--",
                           label="better of LQR and delay-aware LQR")
                ax.set_ylim(0.0, 1.0)
            elif row:
                ax.set_yscale("log")
                ax.axhline(1.5, color="tab:red", linestyle=":", label="bar: 1.5 × LQR")
                ax.axhline(1.0, color="black", linestyle="--", label="LQR")
            else:
                ax.axhline(float(np.mean(lqr_returns)), color="black", linestyle="--", label="LQR (same starts)")
                named = f" ({args.hyperparams.parent.name}/{args.hyperparams.name})" if args.hyperparams else ""
                ax.set_title(f"{algo.upper()} on {args.env}{named}")
            ax.set_ylabel(label)
            if row == panels - 1:
                ax.set_xlabel("env steps")
            ax.grid(alpha=0.3, which="both" if row == 1 else "major")
            ax.legend(loc=("lower right", "upper right", "lower left")[row])
    fig.tight_layout()
    fig.savefig(args.out / "learning_curves.png", dpi=110)
    print(f"wrote {args.out / 'training.md'} and {args.out / 'learning_curves.png'}")


if __name__ == "__main__":
    main()
