"""The robustness suite: every policy over a fixed grid of conditions, each disturbance alone at four levels.

``evaluate.py POLICY... --suite robust`` runs it. The conditions are the
nominal machine, each model of :mod:`segway_gym.sim.disturbances` alone at
four levels, and the registered ``SegwayRobust-v0`` default. The classical
baselines stay designed for the nominal machine (``lqr``, ``pid``); the
delay-aware ``lqr_delay`` knows each condition's motor lag and delay, as an
engineer who measured the drive would. Every policy meets the same starts and,
per condition, the same machines, biases and first pushes.

>>> [c.label for c in robust_conditions()][:4]
['nominal', 'body mass 85 kg', 'body mass 155 kg', 'body mass 185 kg']
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from segway_gym.control import baselines, evaluation
from segway_gym.envs.registration import ROBUST_DEFAULTS

MACHINE_KEYS = ("params", "param_ranges")
"""The keyword arguments that describe the machine itself, which the classical baselines do not know."""


@dataclass(frozen=True)
class Condition:
    """One cell of the grid: a disturbance at one level, as env keyword arguments."""

    disturbance: str
    level: float
    unit: str
    env_kwargs: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        if self.disturbance in ("nominal", "robust default"):
            return self.disturbance
        return f"{self.disturbance} {self.level:g}{' ' if self.unit else ''}{self.unit}"


def robust_conditions() -> list[Condition]:
    """The fixed grid, each disturbance alone at four levels: three a real Segway meets, then one severe
    enough that nominal LQR fails or nearly so (or, for mass and pushes, well beyond a rider). Why each
    level: ``docs/physics.md`` ("The robustness suite")."""
    sensor = np.asarray(ROBUST_DEFAULTS["obs_noise"])
    grid = [Condition("nominal", 0.0, "")]
    # A 50 kg and a 120 kg rider on the 35 kg chassis, a 150 kg load, a 265 kg cargo; the nominal body is 110 kg.
    grid += [Condition("body mass", m, "kg", {"params": {"body_mass": m}}) for m in (85.0, 155.0, 185.0, 300.0)]
    # The centre of gravity 0.6, 1.0, 1.2 and 1.5 m above the axle (nominal 0.8 m).
    grid += [Condition("body length", length, "m", {"params": {"body_length": length}})
             for length in (1.2, 2.0, 2.4, 3.0)]
    grid += [Condition("sensor noise", k, "× robust", {"obs_noise": list(k * sensor)}) for k in (1.0, 10.0, 30.0, 50.0)]
    grid += [Condition("tilt bias", b, "rad", {"tilt_bias": b}) for b in (0.02, 0.05, 0.1, 0.2)]
    grid += [Condition("motor lag", tau, "s", {"motor_time_constant": tau}) for tau in (0.02, 0.05, 0.1, 0.15)]
    grid += [Condition("delay", k, "steps", {"action_delay": k}) for k in (1, 2, 4, 8)]
    grid += [Condition("push", f, "N", {"push_rate": 0.5, "push_force": [f, f], "push_duration": 0.2})
             for f in (100.0, 200.0, 300.0, 500.0)]
    grid.append(Condition("robust default", 0.0, "", dict(ROBUST_DEFAULTS)))
    return grid


def run_suite(policies: dict[str, object], episodes: int = 100, seed: int = 0, base_kwargs: dict | None = None,
              conditions: list[Condition] | None = None,
              progress: Callable[[str], None] | None = None) -> dict:
    """Success, return and cost per step of each policy in each condition.

    ``policies`` maps names to a baseline name (designed per condition) or a
    policy object (used as it is). ``base_kwargs`` (the task's dt, weights...)
    lie under every condition. Returns ``{"conditions": [...], "results":
    {label: {policy: metrics}}}``.
    """
    base_kwargs = dict(base_kwargs or {})
    conditions = robust_conditions() if conditions is None else conditions
    objects = [p for p in policies.values() if not isinstance(p, str)]
    # Every policy gets the observation it was made for: the env shows as many past actions as any needs.
    shown = max([getattr(p, "observation_size", 4) - 4 for p in objects] + [0])
    starts = evaluation.start_states(base_kwargs, episodes, seed)
    results = {}
    for condition in conditions:
        kwargs = {**base_kwargs, **condition.env_kwargs}
        kwargs["observe_actions"] = max(shown, kwargs.get("observe_actions", 0))
        design = {k: v for k, v in kwargs.items() if k not in MACHINE_KEYS}
        results[condition.label] = {}
        for name, policy in policies.items():
            if progress is not None:
                progress(f"{condition.label}: {name}")
            if isinstance(policy, str):
                policy = baselines.baseline(policy, design, seed)
            metrics = evaluation.summarize(evaluation.rollout(policy, kwargs, starts, seed=seed))
            results[condition.label][name] = {key: metrics[key] for key in ("success_rate", "mean_return",
                                                                             "mean_cost")}
    return {"episodes": episodes, "seed": seed, "base_kwargs": base_kwargs,
            "conditions": [{"label": c.label, "disturbance": c.disturbance, "level": c.level, "unit": c.unit,
                            "env_kwargs": c.env_kwargs} for c in conditions],
            "results": results}


def table(suite: dict) -> str:
    """The suite as a markdown table: a row per condition, success / return / cost per step per policy."""
    names = list(next(iter(suite["results"].values())))
    lines = ["| condition | " + " | ".join(f"{n} success | {n} return | {n} cost/step" for n in names) + " |",
             "|---" * (1 + 3 * len(names)) + "|"]
    for label, row in suite["results"].items():
        cells = []
        for name in names:
            m = row[name]
            cells += [f"{m['success_rate']:.0%}", f"{m['mean_return']:.1f}", f"{m['mean_cost']:.4f}"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
