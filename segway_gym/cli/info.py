"""``segway-gym envs`` and ``segway-gym hyperparams``: what the package holds, for users outside a checkout.

    segway-gym envs                      # each registered id: its spaces and episode length
    segway-gym hyperparams               # every packaged hyperparameter file, by its path
    segway-gym hyperparams ppo           # the path of ppo.yml, e.g. for RL Zoo's -conf
    segway-gym hyperparams roa/ppo       # a variant's file
"""

from __future__ import annotations

import argparse
import sys


def envs(argv: list[str] | None = None, prog: str = "segway-gym envs") -> int:
    parser = argparse.ArgumentParser(prog=prog, description="List the registered env ids with their spaces.")
    parser.parse_args(argv)
    import gymnasium as gym

    from segway_gym.envs.registration import ALL_ENV_IDS, ENV_SUMMARIES

    for env_id in ALL_ENV_IDS:
        spec = gym.spec(env_id)
        env = gym.make(env_id)
        print(f"{env_id}: observation {env.observation_space.shape}, action {env.action_space.shape}, "
              f"{spec.max_episode_steps} steps of {env.unwrapped.dt:g} s; {ENV_SUMMARIES[env_id]}")
        env.close()
    return 0


def hyperparams(argv: list[str] | None = None, prog: str = "segway-gym hyperparams") -> int:
    parser = argparse.ArgumentParser(
        prog=prog, description="Print where the packaged hyperparameter files are: RL Baselines3 Zoo's -conf "
                               "takes the path (python -m rl_zoo3.train --algo ppo --env Segway-v0 "
                               "--gym-packages segway_gym -conf \"$(segway-gym hyperparams ppo)\").")
    parser.add_argument("name", nargs="?", metavar="NAME", help="an algorithm (ppo) or a variant (roa/ppo)")
    args = parser.parse_args(argv)
    from segway_gym.rl.hyperparams import HYPERPARAMS_DIR

    files = {path.relative_to(HYPERPARAMS_DIR).with_suffix("").as_posix(): path
             for path in sorted(HYPERPARAMS_DIR.rglob("*.yml"))}
    if args.name is None:
        for name, path in files.items():
            print(f"{name}: {path}")
        return 0
    if args.name not in files:
        print(f"{prog}: error: no packaged hyperparameter file {args.name!r}; there are {', '.join(files)}",
              file=sys.stderr)
        return 2
    print(files[args.name])
    return 0
