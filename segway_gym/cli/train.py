"""Train a Stable-Baselines3 agent on Segway-v0 and keep the whole run.

    python train.py --algo ppo                       # tuned defaults, run folder runs/ppo_<time>/
    python train.py --algo sac --timesteps 30000 --out runs/sac
    python train.py --resume runs/ppo                # continue from the newest checkpoint

Hyperparameters are data: segway_gym/hyperparams/<algo>.yml, keyed by env id
(--hyperparams FILE for your own, --set key:value to override one). The run
folder holds config.yml (enough to reproduce the run), model.zip,
best_model.zip, VecNormalize statistics, monitor CSVs, TensorBoard logs,
checkpoints/ and evaluations.csv; evaluate.py reads it. Ctrl-C or SIGTERM
saves a checkpoint and exits 0.
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime
from pathlib import Path

import yaml

import segway_gym  # noqa: F401  (registers Segway-v0)
from segway_gym.rl import runs
from segway_gym.rl.models import ALGORITHMS, algorithm_class
from segway_gym.rl.training import (
    ConfigError,
    StopOnSignal,
    algorithm_kwargs,
    atomic_save,
    load_hyperparams,
    make_callback,
    make_vec_env,
    newest_checkpoint,
    parse_overrides,
    resolve_policy,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=ALGORITHMS, help="the SB3 algorithm (PPO and SAC are tuned)")
    parser.add_argument("--env", default="Segway-v0", help="Gymnasium env id (default Segway-v0)")
    parser.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY:VALUE", help="env keyword arguments")
    parser.add_argument("--timesteps", type=int, help="env steps to train (default: the hyperparameter file's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, help="parallel envs (default: the hyperparameter file's)")
    parser.add_argument("--vec-env", choices=("batched", "dummy", "subproc"), default="batched",
                        help="batched: one SegwayVectorEnv, no subprocesses (default)")
    parser.add_argument("--hyperparams", type=Path, help="YAML file keyed by env id (default: the packaged one)")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY:VALUE", help="override hyperparameters")
    parser.add_argument("--out", type=Path, help="run folder (default runs/<algo>_<timestamp>)")
    parser.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR from its newest checkpoint")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--eval-freq", type=int, help="env steps between evaluations (default 10000)")
    parser.add_argument("--eval-episodes", type=int, help="episodes per evaluation (default 20)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def resolve_config(args) -> dict:
    """The full, reproducible configuration of a new run from the command line."""
    if args.algo is None:
        raise ConfigError("--algo is required (or --resume DIR)")
    import gymnasium as gym

    if args.env not in gym.registry:
        raise ConfigError(f"unknown env id {args.env!r}")
    hyperparams = load_hyperparams(args.algo, args.env, args.hyperparams)
    hyperparams.update(parse_overrides(args.set))
    if args.timesteps is not None:
        hyperparams["n_timesteps"] = args.timesteps
    if args.n_envs is not None:
        hyperparams["n_envs"] = args.n_envs
    if args.eval_freq is not None:
        hyperparams["eval_freq"] = args.eval_freq
    if args.eval_episodes is not None:
        hyperparams["eval_episodes"] = args.eval_episodes
    hyperparams.setdefault("policy", "MlpPolicy")
    hyperparams.setdefault("eval_freq", 10000)
    hyperparams.setdefault("eval_episodes", 20)
    hyperparams.setdefault("checkpoint_freq", 50000)
    hyperparams["n_timesteps"] = int(float(hyperparams.get("n_timesteps", 100000)))
    hyperparams["n_envs"] = int(hyperparams.get("n_envs", 1))
    for key in ("n_timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        if int(hyperparams[key]) < 1:
            raise ConfigError(f"{key} must be a positive integer, got {hyperparams[key]!r}")
    env_kwargs = parse_overrides(args.env_kwargs)
    if not isinstance(hyperparams.get("train_env_kwargs") or {}, dict):
        raise ConfigError(f"train_env_kwargs must be a mapping of env arguments, "
                          f"got {hyperparams['train_env_kwargs']!r}")
    resolve_policy(hyperparams["policy"], args.algo, hyperparams.get("normalize", False))
    return {
        "algo": args.algo,
        "env_id": args.env,
        "env_kwargs": env_kwargs,
        "seed": args.seed,
        "vec_env": args.vec_env,
        "device": args.device,
        "hyperparams": hyperparams,
        "segway_gym_version": segway_gym.__version__,
        "command": " ".join(sys.argv),
    }


def task_kwargs(config: dict) -> dict:
    """The evaluation task of a run: its env id's registered arguments with the run's --env-kwargs on top."""
    from segway_gym.envs import registration

    if config["env_id"] in registration.ENV_IDS:
        return registration.env_kwargs(config["env_id"], config["env_kwargs"])
    return dict(config["env_kwargs"])


def prepare_run_dir(path: Path | None, algo: str) -> Path:
    path = path or Path("runs") / f"{algo}_{datetime.now():%Y%m%d_%H%M%S}"
    if (path / runs.CONFIG).exists():  # never mix two runs' logs and models in one folder
        raise ConfigError(f"--out {path}: already holds a run ({runs.CONFIG}); continue it with --resume {path} "
                          f"or choose another folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise ConfigError(f"--out {path}: cannot write there ({error.strerror or error})") from None
    return path


def build(config: dict, run_dir: Path, resume_from: Path | None):
    """(model, venv) for a config: fresh, or loaded from a checkpoint with its VecNormalize statistics."""
    from stable_baselines3.common.vec_env import VecNormalize

    hp = config["hyperparams"]
    # Training-only env settings (a wider start distribution, say) on top of the task's; evaluation keeps the task's.
    train_env_kwargs = {**task_kwargs(config), **(hp.get("train_env_kwargs") or {})}
    venv = make_vec_env(config["env_id"], train_env_kwargs, hp["n_envs"], config["seed"], config["vec_env"], run_dir)
    cls = algorithm_class(config["algo"])
    kwargs = algorithm_kwargs(hp, config["algo"])
    normalize = hp.get("normalize", False)
    if resume_from is not None:
        stats = resume_from.with_name(f"{resume_from.stem}_{runs.VECNORMALIZE}")
        if stats.is_file():
            venv = VecNormalize.load(str(stats), venv)
        model = cls.load(resume_from, env=venv, device=config["device"])
        return model, venv
    if normalize:
        normalize_kwargs = normalize if isinstance(normalize, dict) else {}
        venv = VecNormalize(venv, gamma=kwargs.get("gamma", 0.99), **normalize_kwargs)
    policy = resolve_policy(hp["policy"], config["algo"], normalize)
    try:
        model = cls(policy, venv, seed=config["seed"], device=config["device"],
                    tensorboard_log=str(run_dir / runs.TENSORBOARD), verbose=0, **kwargs)
    except (TypeError, ValueError) as error:  # how SB3 and the policies refuse their arguments
        venv.close()
        raise ConfigError(f"{config['algo'].upper()} with these hyperparameters: {error}") from None
    return model, venv


def train(args) -> int:
    if args.resume is not None:
        run_dir = args.resume
        config = runs.load_config(run_dir)
        if config is None:
            raise ConfigError(f"--resume {run_dir}: no {runs.CONFIG} there")
        found = newest_checkpoint(run_dir)
        if found is None:
            raise ConfigError(f"--resume {run_dir}: no checkpoint in {run_dir / runs.CHECKPOINTS}")
        checkpoint, done_steps = found
        if args.timesteps is not None:
            config["hyperparams"]["n_timesteps"] = args.timesteps
    else:
        config = resolve_config(args)
        run_dir = prepare_run_dir(args.out, config["algo"])
        checkpoint, done_steps = None, 0
    hp = config["hyperparams"]
    model, venv = build(config, run_dir, checkpoint)
    if checkpoint is None:  # written once the settings have proved buildable
        with open(run_dir / runs.CONFIG, "w") as handle:
            yaml.safe_dump(config, handle, sort_keys=False)
    remaining = max(0, hp["n_timesteps"] - done_steps)
    started = time.time()
    with StopOnSignal() as stopper:
        callback = make_callback(run_dir, task_kwargs(config), hp["eval_freq"], hp["eval_episodes"],
                                 eval_seed=10_000 + config["seed"], checkpoint_freq=hp["checkpoint_freq"],
                                 stopper=stopper)
        print(f"training {config['algo'].upper()} on {config['env_id']} for {remaining} steps "
              f"({hp['n_envs']} envs, {config['vec_env']}) -> {run_dir}/")
        model.learn(remaining, callback=callback, reset_num_timesteps=checkpoint is None,
                    progress_bar=not args.no_progress, tb_log_name=config["algo"])
        if callback.stopped_by_signal:
            path = callback.checkpoint()
            print(f"stopped by signal {stopper.received} at {model.num_timesteps} steps; checkpoint {path}")
            return 0
        callback.checkpoint()
        final = callback.evaluate()
        atomic_save(model, callback.vecnormalize(), run_dir / runs.MODEL, run_dir / runs.VECNORMALIZE)
    summary(config, run_dir, final, callback, time.time() - started)
    venv.close()
    return 0


def summary(config, run_dir: Path, final: dict, callback, seconds: float) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{config['algo'].upper()} on {config['env_id']} after {final['timesteps']} steps "
                        f"({seconds:.0f} s): {len(callback.starts)} fixed-seed episodes")
    for column in ("policy", "success", "return", "cost/step", "return/LQR", "cost/LQR"):
        table.add_column(column, justify="right")
    best = max(callback.history, key=lambda row: (row["success_rate"], row["mean_return"]))
    rows = ((f"{config['algo']} final", final), (f"{config['algo']} best ({best['timesteps']} steps)", best))
    for label, row in rows:
        table.add_row(label, f"{row['success_rate']:.0%}", f"{row['mean_return']:.2f}", f"{row['mean_cost']:.5f}",
                      f"{row['return_ratio_to_lqr']:.4f}", f"{row['cost_ratio_to_lqr']:.3f}")
    table.add_row("lqr", f"{callback.lqr['success_rate']:.0%}", f"{callback.lqr['mean_return']:.2f}",
                  f"{callback.lqr['mean_cost']:.5f}", "1", "1")
    console = Console(width=120)
    console.print(table)
    console.print(f"run folder: {run_dir}/  (model.zip: final, best_model.zip: the best row above, config.yml, "
                  f"evaluations.csv, checkpoints/, monitor/, tensorboard/)")
    console.print(f"evaluate it: python evaluate.py {run_dir / runs.BEST_MODEL} lqr --out {run_dir / 'eval'}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return train(args)
    except ConfigError as error:
        print(f"train.py: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
