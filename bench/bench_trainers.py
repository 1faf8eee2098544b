"""Env-steps/s of PPO training: the shipped configuration, the parallel one, and the same under other trainers.

    python bench/bench_trainers.py [--envs Segway-v0 SegwayPath-v0 SegwayRobust-v0] [--rounds 3]
                                   [--seconds 20] [--threads 1] [--busy] [--rsl-rl] [--large]

For each env id, in one process and in alternating rounds (so that machine noise
hits each alike), each trainer learns for about --seconds of wall time with no
evaluation callback, after a warm-up rollout and update (numba's compile or cache
load, torch's first optimizer step). The figures are medians over the rounds of
env steps per second of ``model.learn``, rollouts and updates together:

* ``shipped``: the configuration that trained the shipped agent of that id
  (``pretrained:ID/ppo``, its hyperparameters as the manifest records them), with
  SB3's own PPO, as it trained then;
* ``parallel``: the packaged configuration (``segway_gym/hyperparams/ppo.yml``),
  with :class:`segway_gym.rl.parallel.BatchPPO`, what ``segway-gym train --algo ppo``
  runs;
* ``parallel, SB3's loop``: the same configuration with SB3's PPO (its per-env
  rollout loop and numpy buffer): what BatchPPO's own loop adds;
* ``4096 envs`` and ``4096 envs, SB3's loop`` (with --large): the packaged configuration
  with 4096 envs, rollouts of 16 steps, 3 epochs over minibatches of 16384, where
  throughput alone is the aim (it reaches Segway-v0's bar later than the packaged one);
* ``rsl-rl`` (with --rsl-rl; needs ``pip install rsl-rl-lib``): rsl-rl's PPO, the
  one Isaac Lab trains with, over a torch view of the same batch (``torch.from_numpy``,
  no copy), with the parallel configuration's envs, rollout length, epochs,
  minibatches, learning rate and network (a plain MLP: rsl-rl has no mirror actor).

--busy keeps one core spinning beside the run (as a second job would). --threads
sets torch's threads (train.py's ``--threads``, default 1).

``--time-to-bar SECONDS`` measures instead, for rsl-rl's PPO over the same batch,
the wall time until its policy first meets the task's bar
(bench/bench_time_to_bar.py's bars, on the evaluation train.py's runs make: the
config's ``eval_episodes`` from seed 10000 + 0), evaluating every ``eval_freq``
env steps, and stops at SECONDS; ``segway-gym train`` itself is measured by
bench/bench_time_to_bar.py.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_vector import spin  # noqa: E402

from segway_gym.rl import hyperparams as hp_module  # noqa: E402
from segway_gym.rl.builders import make_vec_env  # noqa: E402
from segway_gym.rl.config import new_config, task_kwargs  # noqa: E402

# What the trainer reaches where throughput alone is the aim: 4096 envs, rollouts of 16 steps, minibatches of 16384.
LARGE = ("n_envs:4096", "n_steps:16", "batch_size:16384", "n_epochs:3")


def shipped_config(env_id: str) -> dict:
    """The run config of the shipped ``pretrained:ENV_ID/ppo``: its recorded hyperparameters on the id's task."""
    from segway_gym.pretrained import manifest

    training = manifest()[env_id]["ppo"]["training"]
    config = new_config("ppo", env_id, [], 0, "batched", "cpu", 1, None, [])
    config["hyperparams"] = hp_module.complete(dict(training["config"]), "ppo")
    return config


def build_model(config: dict, algorithm, folder: Path):
    """``algorithm`` (an SB3 class) on the config's training env, as train.py builds it, without callbacks."""
    hp = config["hyperparams"]
    venv = make_vec_env(config, task_kwargs(config), folder / "monitor.csv")
    policy = hp_module.resolve_policy(hp["policy"], "ppo", hp.get("normalize", False))
    return algorithm(policy, venv, seed=0, device="cpu", verbose=0, **hp_module.algorithm_kwargs(hp, "ppo"))


class SB3Trainer:
    def __init__(self, config: dict, algorithm, folder: Path):
        self.model = build_model(config, algorithm, folder)
        self.batch = self.model.n_steps * self.model.n_envs

    def learn(self, steps: int) -> int:
        before = self.model.num_timesteps
        self.model.learn(steps, reset_num_timesteps=False)
        return self.model.num_timesteps - before


class RslRlTrainer:
    """rsl-rl's OnPolicyRunner over a torch view of the config's batch (module docstring)."""

    def __init__(self, config: dict):
        import contextlib
        import io

        from rsl_rl.runners import OnPolicyRunner
        from tensordict import TensorDict

        from segway_gym.envs.registration import batch_class

        hp = config["hyperparams"]
        kwargs = {**task_kwargs(config), **(hp.get("train_env_kwargs") or {})}
        from segway_gym.envs.wrappers import as_env_kwargs

        kwargs.update(as_env_kwargs(hp.get("env_wrapper")))
        batch = batch_class(config["env_id"])(num_envs=hp["n_envs"], **kwargs)
        obs, _ = batch.reset(seed=0)

        class TorchView:
            num_envs, num_actions = batch.num_envs, batch.single_action_space.shape[0]
            max_episode_length, device, cfg = batch.max_episode_steps, "cpu", {}
            episode_length_buf = torch.zeros(batch.num_envs, dtype=torch.long)
            current = torch.from_numpy(obs)

            def get_observations(self):
                return TensorDict({"policy": self.current}, batch_size=[self.num_envs])

            def step(self, actions):
                obs, reward, terminated, truncated, _ = batch.step(actions.numpy())
                done = terminated | truncated
                if done.any():  # rsl-rl, as SB3, expects the new episode's start in the same step
                    obs[done] = batch.reset(options={"reset_mask": done})[0][done]
                self.current = torch.from_numpy(obs)
                return (self.get_observations(), torch.from_numpy(reward.astype(np.float32)),
                        torch.from_numpy(done), {"time_outs": torch.from_numpy(truncated & ~terminated)})

        kwargs = hp_module.algorithm_kwargs(hp, "ppo")
        policy_kwargs = kwargs.get("policy_kwargs", {})
        activation = getattr(policy_kwargs.get("activation_fn"), "__name__", "Tanh").lower()
        net = policy_kwargs.get("net_arch", [64, 64])
        learning_rate = kwargs.get("learning_rate", 3e-4)
        learning_rate = learning_rate(1.0) if callable(learning_rate) else learning_rate
        self.steps_per_env = hp.get("n_steps", 2048)
        cfg = {
            "num_steps_per_env": self.steps_per_env, "save_interval": 10**9, "logger": "tensorboard",
            "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
            "algorithm": {"class_name": "PPO", "num_learning_epochs": hp.get("n_epochs", 10),
                          "num_mini_batches": max(1, hp["n_envs"] * self.steps_per_env // hp.get("batch_size", 64)),
                          "learning_rate": learning_rate, "schedule": "fixed", "entropy_coef": 0.0,
                          "gamma": hp.get("gamma", 0.99), "lam": hp.get("gae_lambda", 0.95),
                          "max_grad_norm": hp.get("max_grad_norm", 0.5), "clip_param": 0.2},
            "actor": {"class_name": "MLPModel", "hidden_dims": list(net), "activation": activation,
                      "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.5}},
            "critic": {"class_name": "MLPModel", "hidden_dims": list(net), "activation": activation},
        }
        with contextlib.redirect_stdout(io.StringIO()):
            self.runner = OnPolicyRunner(TorchView(), cfg, log_dir=None, device="cpu")
        self.batch = hp["n_envs"] * self.steps_per_env

    def learn(self, steps: int) -> int:
        iterations = max(1, steps // self.batch)
        self.runner.learn(iterations)
        return iterations * self.batch


def rsl_rl_time_to_bar(env_id: str, config: dict, limit: float) -> list[str]:
    """rsl-rl's PPO on the parallel configuration, evaluated as train.py's runs are until it meets the bar."""
    from bench_time_to_bar import meets_bar
    from tensordict import TensorDict

    from segway_gym.control.families import control_of
    from segway_gym.rl.callback import EVAL_SEED_OFFSET

    start = time.perf_counter()
    hp, env_kwargs = config["hyperparams"], task_kwargs(config)
    episodes, seed = hp["eval_episodes"], EVAL_SEED_OFFSET + config["seed"]
    family = control_of(env_id)
    measure = family.evaluator(env_kwargs, episodes, seed)
    lqr, ratios = measure(family.baseline("lqr", env_kwargs)), family.add_lqr_ratios
    trainer = RslRlTrainer(config)
    lines, done = [], 0
    while time.perf_counter() - start < limit:
        done += trainer.learn(max(trainer.batch, hp["eval_freq"]))
        actor = trainer.runner.get_inference_policy()

        def policy(obs, actor=actor):
            with torch.no_grad():
                obs = torch.as_tensor(np.asarray(obs, dtype=np.float32))
                return actor(TensorDict({"policy": obs}, batch_size=[len(obs)])).clamp(-1, 1).numpy()
        row = ratios(measure(policy), lqr)
        trainer.runner.alg.train_mode()
        seconds = time.perf_counter() - start
        shown = ", ".join(f"{k.replace('_ratio_to_lqr', ' / LQR')} {v:.3g}" for k, v in row.items()
                          if k.endswith("ratio_to_lqr") or k == "success_rate")
        lines.append(f"| {env_id} | rsl-rl | {done:,} | {seconds:.1f} | {shown} |")
        print(lines[-1], flush=True)
        if meets_bar(env_id, {k: str(v) for k, v in row.items()}):
            break
    return lines


def rate(trainer, seconds: float, rate_guess: float) -> float:
    steps = max(trainer.batch, int(seconds * rate_guess) // trainer.batch * trainer.batch)
    start = time.perf_counter()
    done = trainer.learn(steps)
    return done / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["Segway-v0", "SegwayPath-v0", "SegwayRobust-v0"])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=20.0, help="wall time per trainer and round")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (train.py's --threads)")
    parser.add_argument("--busy", action="store_true", help="keep one core spinning beside the run")
    parser.add_argument("--rsl-rl", action="store_true", help="also rsl-rl's PPO (pip install rsl-rl-lib)")
    parser.add_argument("--large", action="store_true", help="also the parallel configuration at 4096 envs")
    parser.add_argument("--time-to-bar", type=float, metavar="SECONDS",
                        help="rsl-rl's time to the task's bar instead (module docstring)")
    args = parser.parse_args()
    if args.time_to_bar:
        print("| env id | trainer | env steps | s (from its start) | evaluation |\n|---|---|---|---|---|")
        for env_id in args.envs:
            torch.set_num_threads(args.threads)
            rsl_rl_time_to_bar(env_id, new_config("ppo", env_id, [], 0, "batched", "cpu", args.threads, None, []),
                               args.time_to_bar)
        return
    from stable_baselines3 import PPO

    from segway_gym.rl.parallel import BatchPPO

    if args.busy:
        multiprocessing.Process(target=spin, args=(max(0, multiprocessing.cpu_count() - 1),), daemon=True).start()
    print(f"torch threads {args.threads}, {'one core busy beside' if args.busy else 'quiet'}; env steps/s of "
          f"model.learn, median of {args.rounds} rounds of about {args.seconds:g} s each\n")
    print("| env id | trainer | N | n_steps | batch | epochs | env-steps/s | / shipped |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        for env_id in args.envs:
            parallel = new_config("ppo", env_id, [], 0, "batched", "cpu", args.threads, None, [])
            configs = {"shipped": (shipped_config(env_id), PPO), "parallel": (parallel, BatchPPO),
                       "parallel, SB3's loop": (parallel, PPO)}
            if args.large:
                large = new_config("ppo", env_id, [], 0, "batched", "cpu", args.threads, None, list(LARGE))
                configs.update({"4096 envs": (large, BatchPPO), "4096 envs, SB3's loop": (large, PPO)})
            if args.rsl_rl:
                configs["rsl-rl"] = (parallel, None)
            built, rates = {}, {name: [] for name in configs}
            for name, (config, algorithm) in configs.items():
                torch.manual_seed(0)
                built[name] = (RslRlTrainer(config) if algorithm is None
                               else SB3Trainer(config, algorithm, Path(scratch)))
                torch.set_num_threads(args.threads)  # after numba's pool has started (builders.keep_torch_threads)
                built[name].learn(built[name].batch)  # warm-up: compile, first update
                torch.set_num_threads(args.threads)
            guesses = {name: 2e4 for name in configs}
            for _ in range(args.rounds):
                for name, trainer in built.items():
                    value = rate(trainer, args.seconds, guesses[name])
                    guesses[name] = value
                    rates[name].append(value)
            shipped = statistics.median(rates["shipped"])
            for name, (config, _) in configs.items():
                hp = config["hyperparams"]
                value = statistics.median(rates[name])
                print(f"| {env_id} | {name} | {hp['n_envs']} | {hp.get('n_steps')} | {hp.get('batch_size')} | "
                      f"{hp.get('n_epochs')} | {value:,.0f} | {value / shipped:.1f}x |", flush=True)


if __name__ == "__main__":
    main()
