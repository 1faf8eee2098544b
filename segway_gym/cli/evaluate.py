"""Benchmark policies on the Segway envs against LQR, on the same fixed-seed starts.

    python evaluate.py lqr pid zero random --episodes 100 --seed 0 --out results/
    python evaluate.py runs/ppo/best_model.zip lqr --out results/
    python evaluate.py pretrained:ppo pretrained:sac lqr
    python evaluate.py policy.onnx policy.npz lqr
    python evaluate.py lqr lqr_delay pid --env SegwayRobust-v0
    python evaluate.py lqr lqr_delay lqg pid --suite robust --out results/robust/

A POLICY is ``lqr``, ``lqr_delay``, ``lqg``, ``mpc`` (CasADi, the ``optimal`` extra),
``pid``, ``zero``, ``random``; the path of an SB3 model ``.zip`` written by train.py or RL Zoo (its algorithm comes from
the run folder's config.yml or --algo; its VecNormalize statistics are applied
when the folder has them); an exported policy ``.npz`` or ``.onnx`` (export.py);
or a shipped agent, ``pretrained:ppo`` or ``pretrained:SegwayRobust-v0/ppo``.
SB3 .zip files are pickles: SB3 loading an untrusted one runs its code. This command
reads none of their pickles unless --trust-pickle says so (a model without a run
folder, or whose run kept its VecNormalize statistics as a pickle only, needs it);
exported policies never hold any.

--env picks the registered env (default: the models' own run, else Segway-v0);
the two-wheeled SegwayTurn-v0 and SegwayPath-v0 take the baselines lqr, mpc and zero
and SB3 models trained on them (writing results.json, results.md and floor.png,
the tracks on the floor);
--env-kwargs go on top of its arguments. With --out DIR it writes results.json,
results.csv, results.md and the plots trajectories.png, returns.png and
region_of_attraction.png (and with --video, one GIF per policy).

--suite robust runs every policy over the robustness grid of
segway_gym.control.planar.suite instead (the nominal machine, each disturbance alone at
four levels, SegwayRobust-v0's default with its sensor scaled or its machine
ranges widened, and that default itself) and writes robust.json, robust.csv,
robust.md and robust.png to --out. On a two-wheeled env (--env SegwayPath-v0)
it runs the two-wheeled grid of segway_gym.control.two_wheel.suite (a tyre
mismatch among its disturbances, SegwayPathRobust-v0's default as its last cell).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from segway_gym.errors import PolicyError
from segway_gym.sim.validation import seed, writable_folder

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # videos render off-screen

MAX_EPISODES = 10_000
"""--episodes' bound: the episodes run as one batch, whose records (about 60 kB an episode) must fit in memory."""
MAX_ROA_GRID = 101
"""--roa-grid's bound: 101 × 101 starts are one batch of 10,201 episodes (about 0.6 GB of records)."""


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    from segway_gym.control.planar.evaluation import ROA_GRID, ROA_MAX_RATE

    parser = argparse.ArgumentParser(prog=prog, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policies", nargs="+", metavar="POLICY")
    parser.add_argument("--episodes", type=int, default=100, help="paired episodes per policy (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the start states (default 0)")
    parser.add_argument("--out", type=Path, help="folder for results.{json,csv,md} and the plots")
    parser.add_argument("--env", help="registered env id (default: the models' run's, else Segway-v0)")
    parser.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY:VALUE",
                        help="env keyword arguments on top of the env id's, e.g. tilt_weight:5 dt:0.02")
    parser.add_argument("--suite", choices=("robust",), help="run the robustness grid instead (see above)")
    parser.add_argument("--algo", help="algorithm of the .zip models when no config.yml says it")
    parser.add_argument("--trust-pickle", action="store_true",
                        help="load SB3 .zip models and VecNormalize .pkl statistics with pickle, as SB3 does: this "
                             "runs code the files hold, so only for files you trust. Without it nothing is "
                             "unpickled: the policy is built from its run's config.yml and the zip's JSON, its "
                             "weights read with torch.load(weights_only=True), the statistics from the run's .npz")
    parser.add_argument("--roa-grid", type=int, default=ROA_GRID,
                        help="grid points per axis of the region of attraction")
    parser.add_argument("--roa-max-rate", type=float, default=ROA_MAX_RATE,
                        help="rad/s: the grid spans ±this tilt rate")
    parser.add_argument("--no-plots", action="store_true", help="write tables only")
    parser.add_argument("--video", action="store_true", help="write a GIF of episode 0 for each policy to --out")
    return parser


def evaluate(args) -> dict:
    """What the command does: the table (or the suite's) of the POLICY arguments, and the files in --out."""
    from segway_gym.envs.registration import family_of
    from segway_gym.rl.hyperparams import parse_overrides

    overrides = parse_overrides(args.env_kwargs, "--env-kwargs")
    env_id = task_of(args)
    try:
        family = family_of(env_id)
    except ValueError:  # an id of no family: the planar pipeline says which ids it serves
        family = family_of(None)
    return EVALUATORS[family.name](args, overrides)


def evaluate_planar(args, overrides: dict) -> dict:
    """The table of the planar envs: their baselines and the policies trained on them, with the region of
    attraction's map and the robustness suite."""
    from segway_gym import policies
    from segway_gym.control.common import suite_table
    from segway_gym.control.planar import benchmark, evaluation, reports
    resolved = policies.resolve(args.policies, overrides, args.algo,
                                args.seed, args.env, args.trust_pickle)
    if args.suite:
        result = benchmark.robust_suite(benchmark.suite_policies(resolved.policies, args.policies),
                                        resolved.env_kwargs, args.episodes, args.seed)
        print(suite_table(result))
        if args.out is not None:
            written = reports.write_suite(result, args.out, plot=not args.no_plots)
            print(f"wrote {', '.join(written)} to {args.out}/")
        return result
    results, rollouts = benchmark.evaluate(resolved.policies, resolved.model_names, resolved.env_id,
                                           resolved.env_kwargs, args.episodes, args.seed)
    reports.print_table(results)
    if args.out is not None:
        maps = None if args.no_plots else benchmark.regions_of_attraction(
            resolved.policies, resolved.env_kwargs, args.roa_grid, args.roa_max_rate, args.seed, results)
        reports.write_results(results, args.out)
        if maps is not None:
            benchmark.write_plots({name: rollouts[name] for name in resolved.policies}, maps, args.out)
        if args.video:
            start = evaluation.start_states(resolved.env_kwargs, args.episodes, args.seed)[0]
            benchmark.write_videos(resolved.policies, resolved.env_kwargs, start, args.out)
        print(f"wrote {', '.join(sorted(p.name for p in args.out.iterdir() if p.is_file()))} to {args.out}/")
    return results


def task_of(args) -> str | None:
    """The env id the table is on: --env, else the task of the first learned policy given (None: the default)."""
    if args.env is not None:
        return args.env
    from segway_gym.policies import is_policy_file, policy_task

    for spec in args.policies:
        if is_policy_file(spec):
            return policy_task(spec, args.algo)[1]
    return None


def evaluate_two_wheel(args, overrides: dict) -> dict:
    """The table of the two-wheeled envs (SegwayTurn-v0, SegwayPath-v0): their baselines and the policies trained
    on them (SB3 models, exports, shipped agents), on the same episodes."""
    from segway_gym.control.two_wheel import evaluation as two_wheel_evaluation
    from segway_gym.control.two_wheel.baselines import TWO_WHEEL_BASELINES, two_wheel_baseline
    from segway_gym.envs.registration import env_kwargs
    from segway_gym.envs.two_wheel.task import TwoWheelTask
    from segway_gym.policies import is_policy_file, policy_name, policy_task

    env_id = task_of(args)
    files = [spec for spec in args.policies if is_policy_file(spec)]
    unknown = [spec for spec in args.policies if spec not in TWO_WHEEL_BASELINES and spec not in files]
    if unknown:
        raise PolicyError(f"{env_id} is evaluated with the baselines {', '.join(TWO_WHEEL_BASELINES)} and the "
                          f"policies trained on it (.zip, .npz, .onnx, pretrained:), got "
                          f"{', '.join(map(repr, unknown))}")
    exported, saved = {}, None
    for spec in files:
        policy, run_env_id, kwargs = policy_task(spec, args.algo, env_id)
        if run_env_id is not None and run_env_id != env_id:
            raise PolicyError(f"{spec} was trained on {run_env_id}, not {env_id}")
        if policy is not None:
            exported[spec] = policy
        saved = kwargs if saved is None else saved
    kwargs = env_kwargs(env_id, {**(saved or {}), **overrides})
    size = TwoWheelTask.from_kwargs(**kwargs).observation_space().shape[0]
    stems = [Path(spec).stem for spec in files if not spec.startswith("pretrained:")]
    clashing = {stem for stem in stems if stems.count(stem) > 1}
    chosen = {}
    for spec in args.policies:
        name = policy_name(spec, set(chosen), clashing)
        if spec in exported:
            policy = exported[spec]
            if (policy.observation_size, policy.action_size) != (size, 2):
                raise PolicyError(f"{spec}: the policy maps {policy.observation_size} observations to "
                                  f"{policy.action_size} actions, {env_id} has {size} and 2")
            chosen[name] = policy
        elif spec in files:
            from segway_gym.rl import models

            chosen[name] = models.load_model(spec, kwargs, args.algo, args.trust_pickle, env_id=env_id)
        else:
            chosen[name] = two_wheel_baseline(spec, kwargs)
    if args.suite:
        return two_wheel_suite(args, {name: spec if spec in TWO_WHEEL_BASELINES else chosen[name]
                                      for name, spec in zip(chosen, args.policies, strict=True)}, kwargs)
    results, rollouts = two_wheel_evaluation.evaluate(chosen, env_id, kwargs, args.episodes, args.seed)
    two_wheel_evaluation.print_table(results)
    if args.out is not None:
        written = two_wheel_evaluation.write(results, rollouts, args.out, plot=not args.no_plots)
        if args.video:
            written += two_wheel_evaluation.write_videos(chosen, env_id, kwargs, args.seed, args.out)
        print(f"wrote {', '.join(written)} to {args.out}/")
    return results


def two_wheel_suite(args, policies: dict, kwargs: dict) -> dict:
    """``--suite robust`` on a two-wheeled env (:mod:`segway_gym.control.two_wheel.suite`): a baseline (named)
    designed per condition, a learned policy as it is."""
    from tqdm import tqdm

    from segway_gym.control.common import suite_table
    from segway_gym.control.planar import reports
    from segway_gym.control.two_wheel.suite import run_two_wheel_suite, two_wheel_conditions

    conditions = two_wheel_conditions()
    with tqdm(total=len(conditions) * len(policies), desc="suite", leave=False, disable=None) as bar:
        result = run_two_wheel_suite(policies, args.episodes, args.seed, kwargs, conditions,
                                     progress=lambda text: (bar.set_postfix_str(text), bar.update()))
    print(suite_table(result))
    if args.out is not None:
        written = reports.write_suite(result, args.out, plot=not args.no_plots)
        print(f"wrote {', '.join(written)} to {args.out}/")
    return result


EVALUATORS = {"planar": evaluate_planar, "two_wheel": evaluate_two_wheel}
"""Each family's table (by :attr:`segway_gym.envs.core.family.Family.name`)."""


def main(argv: list[str] | None = None, prog: str = "evaluate.py") -> int:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if not 1 <= args.episodes <= MAX_EPISODES:
        parser.error(f"--episodes must be in [1, {MAX_EPISODES}], got {args.episodes}")
    if args.video and args.out is None:
        parser.error("--video needs --out")

    try:
        seed("--seed", args.seed)
        if args.out is not None:  # a folder it can write, before the evaluation rather than after
            writable_folder(args.out, "--out")
        from segway_gym.envs.core.contract import MAX_START_RATE

        if not (np.isfinite(args.roa_max_rate) and 0 < args.roa_max_rate <= MAX_START_RATE):
            raise ValueError(f"--roa-max-rate must be a number in (0, {MAX_START_RATE:g}] rad/s (the fastest start an "
                             f"env takes), got {args.roa_max_rate}")
        if not 2 <= args.roa_grid <= MAX_ROA_GRID:
            raise ValueError(f"--roa-grid must be in [2, {MAX_ROA_GRID}], got {args.roa_grid}")
        evaluate(args)
    except (PolicyError, ValueError, TypeError) as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

