"""Wall time from ``segway-gym train``'s start to its first evaluation that meets the task's bar, seed by seed.

    python bench/bench_time_to_bar.py --env Segway-v0 [--seeds 3 4 5] [--out bench_results/time-to-bar]
                                      [--hyperparams FILE] [--set KEY:VALUE ...] [--full] [--busy]
                                      [--algo sac] [--limit SECONDS]

Each seed is one ``python -m segway_gym train --algo ALGO --env ID --seed S`` in a
fresh process, timed from just before it starts: the imports, numba's compile or
cache load and the set-up count, as a user waits for them. The bench watches the
run's ``evaluations.csv`` and stamps each row as it appears; the first row that
meets the bar ends the run (``--full`` lets it finish, or stop at ``--limit``, then
scores its best model with ``segway-gym evaluate BEST lqr --episodes 100 --seed 0`` as the README's
tables do). The bars, each on the periodic evaluation the packaged configuration
runs (its ``eval_episodes``, on the run's own evaluation seed):

* planar ids: 100% success, return >= 0.99x LQR's, cost per step <= 1.5x LQR's
  (bench/bench_training.py's);
* SegwayPath-v0, SegwayPathRobust-v0: >= 99% success, rms cross-track error no more
  than LQR with pure pursuit's, distance in 10 s >= 1/1.1 of its;
* SegwayTurn-v0: >= 99% success, rms yaw-rate error <= 1.5x LQR's.

The default seeds, 3-5, are ones no tuning used (the packaged configurations were
tuned on seeds 0-2). Writes OUT/ENV/time_to_bar.md (the table) and each run's folder.
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_vector import spin  # noqa: E402

TWO_WHEEL_PATH = ("SegwayPath-v0", "SegwayPathRobust-v0")


def meets_bar(env_id: str, row: dict) -> bool:
    value = {key: float(v) for key, v in row.items() if v not in ("", None)}
    if env_id in TWO_WHEEL_PATH:
        return (value["success_rate"] >= 0.99 and value["rms_cross_track_ratio_to_lqr"] <= 1.0
                and value["distance_ratio_to_lqr"] >= 1 / 1.1)
    if env_id == "SegwayTurn-v0":
        return value["success_rate"] >= 0.99 and value["rms_yaw_rate_error_ratio_to_lqr"] <= 1.5
    return (value["success_rate"] == 1.0 and value["return_ratio_to_lqr"] >= 0.99
            and value["cost_ratio_to_lqr"] <= 1.5)


def read_rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return [row for row in rows if None not in row.values()]  # a row still being written is left for later


def time_to_bar(env_id: str, seed: int, out: Path, extra: list[str], full: bool, poll: float = 0.05,
                algo: str = "ppo", limit: float | None = None) -> dict:
    """One run: (steps, seconds from the command's start) at the first evaluation that meets the bar, and what
    the run did in all."""
    shutil.rmtree(out, ignore_errors=True)
    command = [sys.executable, "-m", "segway_gym", "train", "--algo", algo, "--env", env_id, "--seed", str(seed),
               "--out", str(out), "--no-progress", *extra]
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen, hit = 0, None
    while True:
        finished = process.poll() is not None
        rows = read_rows(out / "evaluations.csv")
        now = time.perf_counter() - start
        for row in rows[seen:]:
            if hit is None and meets_bar(env_id, row):
                hit = {"steps": int(float(row["timesteps"])), "seconds": now, "row": row}
        seen = len(rows)
        if finished or (hit is not None and not full) or (limit is not None and now > limit):
            break
        time.sleep(poll)
    if not finished:
        process.terminate()
    _, stderr = process.communicate()
    if finished and process.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{stderr[-3000:]}")
    result = {"seed": seed, "hit": hit, "rows": seen, "seconds": time.perf_counter() - start,
              "steps": int(float(rows[-1]["timesteps"])) if rows else 0}
    if full:
        evaluation = out / "eval"
        subprocess.run([sys.executable, "-m", "segway_gym", "evaluate", str(out / "best_model.zip"), "lqr",
                        "--env", env_id, "--episodes", "100", "--seed", "0", "--out", str(evaluation), "--no-plots"],
                       check=True, stdout=subprocess.DEVNULL)
        result["best"] = json.loads((evaluation / "results.json").read_text())
    return result


def best_model_cell(env_id: str, policies: dict) -> str:
    """The best model's success and its ratios to LQR's (the family's: return, cost, and on the floor the task's
    own error and distance) on evaluate.py's 100 episodes."""
    from segway_gym.control.families import control_of

    best = control_of(env_id).add_lqr_ratios(policies["best_model"], policies["lqr"])
    shown = {key: value for key, value in best.items() if key.endswith("ratio_to_lqr") or key == "success_rate"}
    return ", ".join(f"{key.replace('_ratio_to_lqr', ' / LQR')} {value:.3g}" for key, value in shown.items())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Segway-v0")
    parser.add_argument("--algo", default="ppo", help="train.py's --algo (default ppo)")
    parser.add_argument("--limit", type=float, metavar="SECONDS", help="stop each run after this wall time")
    parser.add_argument("--seeds", nargs="+", type=int, default=[3, 4, 5])
    parser.add_argument("--hyperparams", type=Path, help="hyperparameter file (default: the algorithm's packaged one)")
    parser.add_argument("--set", nargs="*", default=[], help="hyperparameter overrides, as train.py's --set")
    parser.add_argument("--full", action="store_true", help="let each run finish and score its best model")
    parser.add_argument("--busy", action="store_true", help="keep one core spinning beside the runs")
    parser.add_argument("--out", type=Path, default=Path("bench_results/time-to-bar"))
    args = parser.parse_args()
    extra = (["--hyperparams", str(args.hyperparams)] if args.hyperparams else []) + (
        ["--set", *args.set] if args.set else [])
    if args.busy:
        multiprocessing.Process(target=spin, args=(max(0, multiprocessing.cpu_count() - 1),), daemon=True).start()
    out = args.out / args.env
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"`python bench/bench_time_to_bar.py --algo {args.algo} --env {args.env} "
             f"--seeds {' '.join(map(str, args.seeds))}"
             f"{' ' + ' '.join(extra) if extra else ''}{' --full' if args.full else ''}"
             f"{' --busy' if args.busy else ''}`", "",
             "| seed | steps to bar | s to bar (from the command's start) | steps, s in all |"
             + (" best model on 100 episodes (seed 0) |" if args.full else ""),
             "|---|---|---|---|" + ("---|" if args.full else "")]
    for seed in args.seeds:
        result = time_to_bar(args.env, seed, out / f"seed{seed}", extra, args.full, algo=args.algo,
                             limit=args.limit)
        hit = result["hit"]
        cells = [str(seed), f"{hit['steps']:,}" if hit else "not met", f"{hit['seconds']:.1f}" if hit else "-",
                 f"{result['steps']:,}, {result['seconds']:.1f}"]
        if args.full:
            cells.append(best_model_cell(args.env, result["best"]["policies"]))
        lines.append("| " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    (out / "time_to_bar.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
