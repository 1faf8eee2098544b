"""The two-wheeled robustness suite: every policy over a fixed grid of conditions on a two-wheeled task.

``evaluate.py POLICY... --env SegwayPath-v0 --suite robust`` runs it. As the
planar suite (:mod:`segway_gym.control.planar.suite`) does, each cell is one
disturbance at one level over the task's own settings: the nominal machine; a
heavier or lighter rider; a left/right tyre mismatch (the two-wheeled model's
own); the sensors' noise and bias, scaled from ``SegwayPathRobust-v0``'s; a
slower motor, a longer delay, harder pushes; and SegwayPathRobust-v0's default
itself. The classical baselines are designed for each condition without its
machine (``params``, ``param_ranges``), as in the planar suite; a learned policy
is used as it is and sees the observation it was trained on (a condition never
changes ``observe_actions``). Every policy meets the same starts, paths or
commands, machines and first pushes in a cell (the same seed).

>>> [c.label for c in two_wheel_conditions()][:6]
['nominal', 'body mass 85 kg', 'body mass 155 kg', 'body mass 185 kg', 'body mass 300 kg', 'tyre mismatch 2 mm']
"""

from __future__ import annotations

from collections.abc import Callable

from segway_gym.control.common import SUITE_METRICS, TILT_BIASES, Condition, designed_for
from segway_gym.control.two_wheel import evaluation as two_wheel_evaluation
from segway_gym.control.two_wheel.baselines import two_wheel_baseline
from segway_gym.envs.registration import TWO_WHEEL_ROBUST_DEFAULTS

DISTURBANCE_KEYS = frozenset(TWO_WHEEL_ROBUST_DEFAULTS) - {"observe_actions"}
"""What a condition may set: the robust models' arguments (the machine's ranges among them)."""


def scaled_sensor(factor: float) -> dict:
    """SegwayPathRobust-v0's sensors ``factor`` times worse: each reading's noise and the range of the IMU's bias
    (the bias only up to the planar suite's worst level, 0.2 rad, as there). 1 is the robust default's own."""
    robust = TWO_WHEEL_ROBUST_DEFAULTS
    return {"obs_noise": [factor * std for std in robust["obs_noise"]],
            "tilt_bias": min(factor * robust["tilt_bias"], TILT_BIASES[-1])}


def two_wheel_conditions() -> list[Condition]:
    """The fixed grid, each disturbance at four levels: the planar suite's levels where the disturbance is the
    same (``docs/physics.md``, "The robustness suite"), and a tyre mismatch from a soft tyre (2 mm) to a flat
    one (16 mm)."""
    grid = [Condition("nominal", 0.0, "")]
    grid += [Condition("body mass", m, "kg", {"params": {"body_mass": m}}) for m in (85.0, 155.0, 185.0, 300.0)]
    grid += [Condition("tyre mismatch", mm, "mm", {"params": {"wheel_radius_difference": mm / 1000.0}})
             for mm in (2.0, 4.0, 8.0, 16.0)]
    grid += [Condition("sensor noise", k, "× robust", scaled_sensor(k)) for k in (1.0, 10.0, 30.0, 50.0)]
    grid += [Condition("motor lag", tau, "s", {"motor_time_constant": tau}) for tau in (0.02, 0.05, 0.1, 0.15)]
    grid += [Condition("delay", k, "steps", {"action_delay": k}) for k in (1, 2, 4, 8)]
    grid += [Condition("push", f, "N", {"push_rate": 0.5, "push_force": [f, f], "push_duration": 0.2})
             for f in (100.0, 200.0, 300.0, 500.0)]
    grid.append(Condition("robust default", 0.0, "",
                          {k: v for k, v in TWO_WHEEL_ROBUST_DEFAULTS.items() if k in DISTURBANCE_KEYS}))
    return grid


def base_kwargs(env_kwargs: dict) -> dict:
    """A two-wheeled task's own settings (goal, path, weights, machine, observed actions...) without its
    disturbances: what the grid lies on."""
    return {k: v for k, v in env_kwargs.items() if k not in DISTURBANCE_KEYS}


def run_two_wheel_suite(policies: dict[str, object], episodes: int = 100, seed: int = 0,
                        env_kwargs: dict | None = None, conditions: list[Condition] | None = None,
                        progress: Callable[[str], None] | None = None) -> dict:
    """Success, return and cost per step of each policy in each condition, over ``env_kwargs`` without its
    disturbances. ``policies`` maps names to a baseline name (designed per condition) or a policy object.
    Returns the planar suite's layout, ``{"conditions": [...], "results": {label: {policy: metrics}}}``, which
    :func:`segway_gym.control.common.suite_table` and ``write_suite`` take."""
    base = base_kwargs(dict(env_kwargs or {}))
    conditions = two_wheel_conditions() if conditions is None else conditions
    results = {}
    for condition in conditions:
        kwargs = {**base, **condition.env_kwargs}
        results[condition.label] = {}
        for name, policy in policies.items():
            if progress is not None:
                progress(f"{condition.label}: {name}")
            if isinstance(policy, str):
                policy = two_wheel_baseline(policy, designed_for(kwargs))
            metrics = two_wheel_evaluation.summarize(two_wheel_evaluation.rollout(policy, kwargs, episodes, seed))
            results[condition.label][name] = {key: metrics[key] for key in SUITE_METRICS}
    return {"episodes": episodes, "seed": seed, "base_kwargs": base,
            "conditions": [{"label": c.label, "disturbance": c.disturbance, "level": c.level, "unit": c.unit,
                            "env_kwargs": c.env_kwargs} for c in conditions],
            "results": results}
