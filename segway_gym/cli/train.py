"""Train a Stable-Baselines3 agent on a Segway env and keep the whole run.

    python train.py --algo ppo                          # tuned defaults, run folder runs/ppo_<time>/
    python train.py --algo sac --timesteps 30000 --out runs/sac
    python train.py --resume runs/ppo                   # continue from the newest checkpoint
    python train.py --hyperparams runs/ppo/config.yml --out runs/ppo_again   # replay a run

Hyperparameters are data: segway_gym/hyperparams/<algo>.yml, keyed by env id
(--hyperparams FILE for your own, or a run's config.yml to replay it; --set
key:value to override, repeatable). The run folder holds config.yml, model.zip,
best_model.zip with its record best.yml, VecNormalize statistics, monitor CSVs,
TensorBoard logs, checkpoints/ and evaluations.csv; evaluate.py reads it.
What it keeps through Ctrl-C, SIGTERM, kill -9 and a crash: segway_gym.rl.experiment.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from segway_gym.cli import sibling
from segway_gym.errors import SegwayGymError
from segway_gym.rl import runs
from segway_gym.rl.algorithms import ALGORITHMS
from segway_gym.rl.signals import StopOnSignal


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=ALGORITHMS, help="the SB3 algorithm (PPO and SAC are tuned)")
    parser.add_argument("--env", help="Gymnasium env id (default Segway-v0, or the replayed run's)")
    parser.add_argument("--env-kwargs", nargs="+", action="extend", default=[], metavar="KEY:VALUE",
                        help="env keyword arguments (repeatable)")
    parser.add_argument("--timesteps", type=int, help="env steps to train (default: the hyperparameter file's)")
    parser.add_argument("--seed", type=int, help="default 0 (or the replayed run's)")
    parser.add_argument("--n-envs", type=int, help="parallel envs (default: the hyperparameter file's)")
    parser.add_argument("--vec-env", choices=("batched", "dummy", "subproc"),
                        help="batched: one SegwayVectorEnv, no subprocesses (default); dummy or subproc: SB3's, "
                             "which run any env_wrapper")
    parser.add_argument("--hyperparams", type=Path,
                        help="YAML file keyed by env id (default: the packaged one), or a run's config.yml")
    parser.add_argument("--set", nargs="+", action="extend", default=[], metavar="KEY:VALUE",
                        help="override hyperparameters (repeatable; later wins)")
    parser.add_argument("--out", type=Path, help="run folder (default runs/<algo>_<timestamp>)")
    parser.add_argument("--resume", type=Path, metavar="DIR",
                        help="continue the run in DIR from its newest checkpoint, as its config.yml says; only "
                             "--timesteps (train on to N), --threads and --device may change it, and any other "
                             "option that differs from the run is refused")
    parser.add_argument("--device", help="torch device: cpu (default), cuda, auto...")
    parser.add_argument("--threads", type=int,
                        help="torch threads (default 1: several fight over shared cores; see docs/training.md)")
    parser.add_argument("--eval-freq", type=int, help="env steps between evaluations (default 10000)")
    parser.add_argument("--eval-episodes", type=int, help="episodes per evaluation (default 20)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def train(args, startup: StopOnSignal, prog: str = "train.py") -> int:
    from segway_gym.rl import experiment
    from segway_gym.rl.config import new_config

    if startup.received is not None:  # while torch and SB3 were imported: nothing written yet
        print(f"{prog}: interrupted while starting; nothing was written", file=sys.stderr)
        return 130
    config = None
    if args.resume is None:
        config = new_config(
            args.algo, args.env, args.env_kwargs, args.seed, args.vec_env, args.device, args.threads,
            args.hyperparams, args.set, args.timesteps, args.n_envs, args.eval_freq, args.eval_episodes,
            command=" ".join(sys.argv))
    started = time.time()
    options = {key: value for key, value in vars(args).items() if key not in ("resume", "no_progress")}
    config, run_dir, callback = experiment.run(config, args.out, args.resume, options,
                                               progress_bar=not args.no_progress)
    if callback is not None:
        summary(config, run_dir, callback, time.time() - started, sibling(prog, "evaluate"))
    return 0


def summary(config, run_dir: Path, callback, seconds: float, evaluate: str = "python evaluate.py") -> None:
    from rich.console import Console
    from rich.table import Table

    from segway_gym.envs.registration import DEFAULT_ENV_ID
    from segway_gym.rl.scoring import score

    final = callback.final
    table = Table(title=f"{config['algo'].upper()} on {config['env_id']} after {final['timesteps']} steps "
                        f"({seconds:.0f} s): {config['hyperparams']['eval_episodes']} fixed-seed episodes")
    for column in ("policy", "success", "return", "cost/step", "return/LQR", "cost/LQR"):
        table.add_column(column, justify="right")
    best = max(callback.history, key=score)
    rows = ((f"{config['algo']} final", final), (f"{config['algo']} best ({best['timesteps']} steps)", best))
    for label, row in rows:
        table.add_row(label, f"{row['success_rate']:.0%}", f"{row['mean_return']:.2f}", f"{row['mean_cost']:.5f}",
                      f"{row['return_ratio_to_lqr']:.4f}", f"{row['cost_ratio_to_lqr']:.3f}")
    table.add_row("lqr", f"{callback.lqr['success_rate']:.0%}", f"{callback.lqr['mean_return']:.2f}",
                  f"{callback.lqr['mean_cost']:.5f}", "1", "1")
    console = Console(width=120)
    console.print(table)
    console.print(f"run folder: {run_dir}/  (model.zip: final; best_model.zip: the best evaluation of the run, "
                  f"{runs.BEST_RECORD}; config.yml, evaluations.csv, checkpoints/, monitor/, tensorboard/)")
    console.print(f"evaluate it: {evaluate} {run_dir / runs.BEST_MODEL} lqr --out {run_dir / 'eval'}"
                  + (f" --env {config['env_id']}" if config["env_id"] != DEFAULT_ENV_ID else ""))


def main(argv: list[str] | None = None, prog: str = "train.py") -> int:
    args = build_parser(prog).parse_args(argv)
    # From here on a Ctrl-C is a flag, not an exception that a library's bare except could swallow during the
    # slow imports and set-up; the run stops at its first step, or before it starts (segway_gym.rl.signals).
    with StopOnSignal() as startup:
        try:
            return train(args, startup, prog)
        except SegwayGymError as error:
            print(f"{prog}: error: {error}", file=sys.stderr)
            return 2


if __name__ == "__main__":
    sys.exit(main())
