"""The control side of each model family: its baselines, its evaluation and what a shipped agent reports.

The envs' family record (:class:`segway_gym.envs.core.family.Family`) says what a
machine is; this one, keyed by the same name, says how it is controlled and
measured, with one signature per function across families. Training
evaluations, shipping and the command line ask :func:`control_of` for an id,
never the id's spelling.

>>> from segway_gym.control.families import control_of
>>> control_of("SegwayPath-v0").baselines
('lqr', 'mpc', 'zero')
>>> measure = control_of("Segway-v0").evaluator({}, episodes=4, seed=0)
>>> round(measure(control_of("Segway-v0").baseline("lqr", {}))["success_rate"], 2)
1.0
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from segway_gym.control import common
from segway_gym.control.planar import baselines, evaluation
from segway_gym.control.two_wheel import baselines as two_wheel_baselines
from segway_gym.control.two_wheel import evaluation as two_wheel_evaluation
from segway_gym.envs.registration import family_of


@dataclasses.dataclass(frozen=True)
class ControlFamily:
    """How one family's machine is controlled and measured.

    * ``baselines``: the classical policies by name; ``baseline(name, env_kwargs, seed)`` designs one for the task
      of ``env_kwargs`` (``seed`` seeds ``random``);
    * ``evaluator(env_kwargs, episodes, seed)``: a function from a policy to its metrics on those fixed episodes
      (the same starts, machines and commands for every policy it is given);
    * ``add_lqr_ratios(metrics, lqr_metrics)``: the metrics with their ratios to LQR's on the same episodes;
    * ``score_against_lqr(policy, env_kwargs, episodes, seed)``: both at once (what a shipped agent is checked by);
    * ``reported``: what a shipped agent's manifest records of its evaluation (those its task has).
    """

    baselines: tuple[str, ...]
    baseline: Callable
    evaluator: Callable[[dict, int, int], Callable]
    add_lqr_ratios: Callable[[dict, dict], dict]
    score_against_lqr: Callable
    reported: tuple[str, ...]


def _planar_evaluator(env_kwargs: dict, episodes: int, seed: int):
    starts = evaluation.start_states(env_kwargs, episodes, seed)  # drawn once: each call meets the same
    return lambda policy: evaluation.summarize(evaluation.rollout(policy, env_kwargs, starts))


def _two_wheel_evaluator(env_kwargs: dict, episodes: int, seed: int):
    return lambda policy: two_wheel_evaluation.summarize(
        two_wheel_evaluation.rollout(policy, env_kwargs, episodes, seed))


def _two_wheel_baseline(name: str, env_kwargs: dict, seed: int = 0):
    return two_wheel_baselines.two_wheel_baseline(name, env_kwargs)


CONTROL = {
    "planar": ControlFamily(baselines.BASELINES, baselines.baseline, _planar_evaluator, common.add_lqr_ratios,
                            evaluation.score_against_lqr, evaluation.REPORTED),
    "two_wheel": ControlFamily(two_wheel_baselines.TWO_WHEEL_BASELINES, _two_wheel_baseline, _two_wheel_evaluator,
                               two_wheel_evaluation.add_lqr_ratios, two_wheel_evaluation.score_against_lqr,
                               two_wheel_evaluation.TWO_WHEEL_REPORTED),
}
"""Each family's control side, by the family's name (:attr:`segway_gym.envs.core.family.Family.name`)."""


def control_of(env_id: str | None) -> ControlFamily:
    """The control side of ``env_id``'s family (None: the default task's); ValueError for an id of no family."""
    return CONTROL[family_of(env_id).name]
