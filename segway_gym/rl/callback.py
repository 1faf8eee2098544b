"""The SB3 callback of a training run: periodic fixed-seed evaluations against LQR, the best model, checkpoints.

Every ``eval_freq`` env steps it scores the policy on ``eval_episodes`` starts
of the task (and, where the config asks, the region of attraction and the
robustness suite's conditions), appends the row to ``evaluations.csv``, keeps
``best_model.zip`` when the row beats the record (:mod:`segway_gym.rl.scoring`),
and writes a rolling checkpoint; it also follows the sensor curriculum and the
stop flag of a signal.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from pathlib import Path

from segway_gym.control.families import control_of
from segway_gym.control.planar import reachability, suite
from segway_gym.rl import runs
from segway_gym.rl.builders import keep_torch_threads, training_curriculum, training_kwargs
from segway_gym.rl.config import task_kwargs
from segway_gym.rl.folder import RunFolder
from segway_gym.rl.hyperparams import CONDITION_EPISODES
from segway_gym.rl.models import SB3Policy, run_policy
from segway_gym.rl.scoring import score
from segway_gym.rl.signals import StopOnSignal

EVAL_SEED_OFFSET = 10_000
"""Training evaluations draw their starts from seed EVAL_SEED_OFFSET + the run's seed: not the seeds that
evaluate.py reports on."""
REPLAY_BUFFER_LIMIT = 2**30
"""Bytes: a larger replay buffer is not saved with the checkpoints (a warning says so)."""


def make_callback(folder: RunFolder, config: dict, stopper: StopOnSignal,
                  on_evaluation: Callable[[dict], bool] | None = None):
    """One SB3 callback: evaluations against LQR with the best-model record, rolling and periodic
    checkpoints, and the stop flag of a signal. ``on_evaluation(row)`` returning False stops the run early
    (``callback.stopped_early``): tune.py's pruning."""
    from stable_baselines3.common.callbacks import BaseCallback

    hp, env_kwargs = config["hyperparams"], task_kwargs(config)

    class SegwayCallback(BaseCallback):
        def __init__(self):
            super().__init__()
            self.eval_seed = EVAL_SEED_OFFSET + config["seed"]
            # The family's own episodes and metrics; extras it does not serve are refused by the config's check.
            self.family = control_of(config["env_id"])
            self.measure = self.family.evaluator(env_kwargs, hp["eval_episodes"], self.eval_seed)
            reference = self.family.baseline("lqr", env_kwargs)
            self.lqr = self.measure(reference)
            self.roa = reachability.RegionOfAttraction(env_kwargs, reference) if hp.get("eval_roa") else None
            self.curriculum = training_curriculum(config, training_kwargs(config, env_kwargs))
            self.curriculum_stage: int | None = None
            self.conditions = None
            if hp.get("eval_conditions"):
                self.conditions = suite.ConditionCheck(env_kwargs, hp["eval_conditions"],
                                                       hp.get("eval_condition_episodes", CONDITION_EPISODES),
                                                       EVAL_SEED_OFFSET + config["seed"])
            record = folder.best_record()
            self.best = tuple(record["score"]) if record else None
            self.last_eval = self.last_checkpoint = 0
            self.history: list[dict] = []
            self.started = time.time() - folder.wall_time()  # a resumed run's clock goes on from where it was
            self.stopped_by_signal = False
            self.stopped_early = False
            self.keep_buffer = True

        def vecnormalize(self):
            """The model's VecNormalize wrapper, or None where the run does not normalise."""
            from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_wrapper

            return unwrap_vec_wrapper(self.model.get_env(), VecNormalize)  # under a VecFrameStack, if any

        def _on_training_start(self) -> None:
            # learn() has just reset the training env, after __init__ ran the evaluations' batches once: whichever
            # started numba's pool has, and the later passes leave the count alone.
            keep_torch_threads(config)
            self.last_eval = self.last_checkpoint = self.num_timesteps
            self.follow_curriculum()
            buffer = getattr(self.model, "replay_buffer", None)
            if buffer is not None:
                size = sum(getattr(buffer, name).nbytes for name in ("observations", "next_observations", "actions",
                                                                      "rewards", "dones")
                           if getattr(buffer, name, None) is not None)
                self.keep_buffer = size <= REPLAY_BUFFER_LIMIT
                if not self.keep_buffer:
                    warnings.warn(f"the replay buffer ({size / 2**30:.1f} GiB) is larger than "
                                  f"{REPLAY_BUFFER_LIMIT / 2**30:.0f} GiB and is not saved with the checkpoints: "
                                  f"a resume starts with an empty one", stacklevel=2)

        def _on_rollout_start(self) -> None:
            self.follow_curriculum()

        def follow_curriculum(self) -> None:
            """The training env's sensor at the curriculum's stage for this step count (set when it changes)."""
            if self.curriculum is None:
                return
            stage = self.curriculum.stage(self.num_timesteps)
            if stage != self.curriculum_stage:
                self.training_env.env_method("set_sensor", **self.curriculum.levels(stage))
                self.curriculum_stage = stage

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last_eval >= hp["eval_freq"]:
                self.last_eval = self.num_timesteps
                row = self.evaluate()
                self.checkpoint(runs.ROLLING)
                if on_evaluation is not None and not on_evaluation(row):
                    self.stopped_early = True
                    return False
            if self.num_timesteps - self.last_checkpoint >= hp["checkpoint_freq"]:
                self.last_checkpoint = self.num_timesteps
                self.checkpoint(runs.PERIODIC)
            if stopper.received is not None:
                self.stopped_by_signal = True
                return False
            return True

        def evaluate(self) -> dict:
            normalizer = self.vecnormalize()
            policy = run_policy(SB3Policy(self.model, normalizer, hp.get("frame_stack", 1)), hp, env_kwargs)
            metrics = self.family.add_lqr_ratios(self.measure(policy), self.lqr)
            if self.roa is not None:
                metrics.update(self.roa.measure(policy))
            if self.conditions is not None:
                metrics.update(self.conditions.measure(policy))
            if self.curriculum is not None:  # how far the training env's sensor has come, 0 to 1
                metrics["curriculum_progress"] = self.curriculum_stage / self.curriculum.stages
            row = {"timesteps": self.num_timesteps, "wall_time_s": round(time.time() - self.started, 2), **metrics}
            self.history.append(row)
            folder.append_evaluation(row)
            for key in ("success_rate", "mean_return", "mean_cost", "return_ratio_to_lqr", "cost_ratio_to_lqr"):
                self.logger.record(f"eval/{key}", metrics[key])
            if self.best is None or score(row) > self.best:
                self.best = score(row)
                folder.save_best(self.model, normalizer, row)
            return row

        def checkpoint(self, kind: str = runs.ROLLING) -> Path:
            keep_buffer = self.keep_buffer and hasattr(self.model, "replay_buffer") and kind == runs.ROLLING
            return folder.save_checkpoint(self.model, self.vecnormalize(), kind, keep_buffer)

    return SegwayCallback()

