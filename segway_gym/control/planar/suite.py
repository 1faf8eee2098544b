"""The robustness suite: every policy over a fixed grid of conditions, each disturbance at four levels.

``evaluate.py POLICY... --suite robust`` runs it. The conditions are the
nominal machine; each model of :mod:`segway_gym.sim.disturbances` alone at
four levels (the IMU's noise alone, and the whole sensor scaled: every
reading's noise, the encoder's step and the bias); two axes over the
registered ``SegwayRobust-v0`` default, one scaling its sensor, one widening
its machine ranges; and that default itself. ``docs/physics.md`` ("The
robustness suite") says what each axis tests and why its levels. The classical
baselines stay designed for the nominal machine (``lqr``, ``pid``); the
delay-aware ``lqr_delay`` knows each condition's motor lag and delay, as an
engineer who measured the drive would. Every policy meets the same starts and,
per condition, the same machines, biases and first pushes.

>>> [c.label for c in robust_conditions()][:4]
['nominal', 'body mass 85 kg', 'body mass 155 kg', 'body mass 185 kg']
>>> scaled_sensor(10.0)["position_resolution"], scaled_sensor(10.0)["tilt_bias"], scaled_sensor(50.0)["tilt_bias"]
(0.015, 0.2, 0.2)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from segway_gym.control.common import SUITE_METRICS, TILT_BIASES, Condition, designed_for
from segway_gym.control.planar import baselines, evaluation
from segway_gym.envs.registration import ROBUST_DEFAULTS
from segway_gym.sim.disturbances import MODELS

DISTURBANCE_KEYS = frozenset({name for model in MODELS for name in model.__dataclass_fields__} | {"observe_actions"})
"""The keyword arguments of the disturbance models (and the action observation): what each condition sets."""


def base_kwargs(env_kwargs: dict) -> dict:
    """A task's own settings (dt, limits, weights, machine...) without its disturbances: what the grid lies on."""
    return {k: v for k, v in env_kwargs.items() if k not in DISTURBANCE_KEYS}


SENSOR_KEYS = ("obs_noise", "position_resolution", "tilt_bias")
"""The sensor model of the robust default: every reading's noise, the encoder's step, the IMU's bias."""
MACHINE_FLOOR = 0.1
"""A widened range keeps its low end at this share of its centre at least (a body inertia below 0 is no machine)."""


def scaled_sensor(factor: float) -> dict:
    """The robust default's whole sensor model, ``factor`` times worse: each reading's noise, the encoder's step
    and the range of the IMU's bias, so no reading is exact. 1 is the robust default's own.

    The bias grows only up to the tilt bias axis's worst level (``TILT_BIASES[-1]``, 0.2 rad): past it a cell
    would measure the bias alone, and at 50 × (±1 rad, beyond the tilt limit) every policy fails from the start.
    """
    return {"obs_noise": [factor * std for std in ROBUST_DEFAULTS["obs_noise"]],
            "position_resolution": factor * ROBUST_DEFAULTS["position_resolution"],
            "tilt_bias": min(factor * ROBUST_DEFAULTS["tilt_bias"], TILT_BIASES[-1])}


def widened_machines(factor: float) -> dict:
    """The robust default's machine ranges with their half-widths ``factor`` times as wide about the same centres
    (each low end at :data:`MACHINE_FLOOR` of its centre at least). 1 is the robust default's own."""
    ranges = {}
    for name, (low, high) in ROBUST_DEFAULTS["param_ranges"].items():
        centre, grow = 0.5 * (low + high), 0.5 * (factor - 1.0) * (high - low)  # exact at 1
        ranges[name] = [max(low - grow, MACHINE_FLOOR * centre), high + grow]
    return {"param_ranges": ranges}


def robust_conditions() -> list[Condition]:
    """The fixed grid, each disturbance at four levels: three a real Segway meets, then one severe enough that
    nominal LQR fails or nearly so (or, for mass and pushes, well beyond a rider). Why each level:
    ``docs/physics.md`` ("The robustness suite")."""
    sensor = np.asarray(ROBUST_DEFAULTS["obs_noise"])
    grid = [Condition("nominal", 0.0, "")]
    # A 50 kg and a 120 kg rider on the 35 kg chassis, a 150 kg load, a 265 kg cargo; the nominal body is 110 kg.
    grid += [Condition("body mass", m, "kg", {"params": {"body_mass": m}}) for m in (85.0, 155.0, 185.0, 300.0)]
    # The centre of gravity 0.6, 1.0, 1.2 and 1.5 m above the axle (nominal 0.8 m).
    grid += [Condition("body length", length, "m", {"params": {"body_length": length}})
             for length in (1.2, 2.0, 2.4, 3.0)]
    # The IMU's noise alone (the cells that were "sensor noise" until the whole sensor scaled; x stays exact).
    grid += [Condition("IMU noise", k, "× robust", {"obs_noise": list(k * sensor)}) for k in (1.0, 10.0, 30.0, 50.0)]
    grid += [Condition("sensor noise", k, "× robust", scaled_sensor(k)) for k in (1.0, 10.0, 30.0, 50.0)]
    grid += [Condition("tilt bias", b, "rad", {"tilt_bias": b}) for b in TILT_BIASES]
    grid += [Condition("motor lag", tau, "s", {"motor_time_constant": tau}) for tau in (0.02, 0.05, 0.1, 0.15)]
    grid += [Condition("delay", k, "steps", {"action_delay": k}) for k in (1, 2, 4, 8)]
    grid += [Condition("push", f, "N", {"push_rate": 0.5, "push_force": [f, f], "push_duration": 0.2})
             for f in (100.0, 200.0, 300.0, 500.0)]
    # SegwayRobust-v0's default with one part made worse: its sensor, or how far its machines stray.
    grid += [Condition("robust, sensor", k, "×", {**ROBUST_DEFAULTS, **scaled_sensor(k)})
             for k in (1.0, 10.0, 30.0, 50.0)]
    grid += [Condition("robust, machines", k, "× ranges", {**ROBUST_DEFAULTS, **widened_machines(k)})
             for k in (1.0, 1.5, 2.0, 3.0)]
    grid.append(Condition("robust default", 0.0, "", dict(ROBUST_DEFAULTS)))
    return grid


def conditions_named(labels) -> list[Condition]:
    """The grid's conditions of these labels (or keys), in the order given; ValueError names any unknown one."""
    grid = robust_conditions()
    by_name = {c.label: c for c in grid} | {c.key: c for c in grid}
    if isinstance(labels, str) or not isinstance(labels, (list, tuple)) or not labels:
        raise ValueError(f"eval_conditions must be a non-empty list of the robust suite's conditions, got {labels!r}")
    unknown = [label for label in labels if not isinstance(label, str) or label not in by_name]
    if unknown:
        raise ValueError(f"eval_conditions: unknown condition {unknown[0]!r}; the suite's are "
                         f"{', '.join(c.key for c in grid)}")
    chosen = [by_name[label] for label in labels]
    if len({c.key for c in chosen}) != len(chosen):
        raise ValueError(f"eval_conditions names a condition twice: {labels!r}")
    return chosen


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
        kwargs = condition.env_kwargs_on(base_kwargs, shown)
        design = designed_for(kwargs)
        results[condition.label] = {}
        for name, policy in policies.items():
            if progress is not None:
                progress(f"{condition.label}: {name}")
            if isinstance(policy, str):
                policy = baselines.baseline(policy, design, seed)
            metrics = evaluation.summarize(evaluation.rollout(policy, kwargs, starts, seed=seed))
            results[condition.label][name] = {key: metrics[key] for key in SUITE_METRICS}
    return {"episodes": episodes, "seed": seed, "base_kwargs": base_kwargs,
            "conditions": [{"label": c.label, "disturbance": c.disturbance, "level": c.level, "unit": c.unit,
                            "env_kwargs": c.env_kwargs} for c in conditions],
            "results": results}


class ConditionCheck:
    """train.py's ``eval_conditions`` measurement: a policy's success on some of the grid's conditions, over
    the task's own settings, beside the classical baselines' (:data:`CLASSICAL`) on the same starts,
    machines, biases and noise.

    >>> check = ConditionCheck({}, ["tilt_bias_0_2_rad"], episodes=4, seed=1)
    >>> check.classical
    {'tilt_bias_0_2_rad': {'lqr': 1.0, 'lqr_delay': 1.0}}
    >>> check.measure(baselines.baseline("zero", {}))["success_tilt_bias_0_2_rad"]
    0.0
    """

    CLASSICAL = ("lqr", "lqr_delay")
    """The baselines a policy must beat on each condition (each designed for that condition's lag and delay)."""

    def __init__(self, env_kwargs: dict, labels, episodes: int, seed: int):
        from segway_gym.envs.planar.task import SegwayTask

        self.conditions = conditions_named(labels)
        base = base_kwargs(env_kwargs)
        shown = SegwayTask.from_kwargs(**env_kwargs).observe_actions
        self.kwargs = {c.key: c.env_kwargs_on(base, shown) for c in self.conditions}
        self.starts = evaluation.start_states(base, episodes, seed)
        self.seed = seed
        self.classical = {key: {name: self._success(baselines.baseline(name, designed_for(kwargs), seed), kwargs)
                                for name in self.CLASSICAL} for key, kwargs in self.kwargs.items()}

    def _success(self, policy, kwargs: dict) -> float:
        return evaluation.summarize(evaluation.rollout(policy, kwargs, self.starts, seed=self.seed))["success_rate"]

    def measure(self, policy) -> dict[str, float]:
        """``success_KEY`` per condition; ``conditions_success``, their mean, beside the better classical
        baseline's, ``conditions_classical_success``; ``conditions_ahead``, the share of the conditions where
        the policy is :func:`ahead` of the baselines."""
        success = {key: self._success(policy, kwargs) for key, kwargs in self.kwargs.items()}
        return {**{f"success_{key}": s for key, s in success.items()},
                "conditions_success": float(np.mean(list(success.values()))),
                "conditions_classical_success": float(np.mean([max(c.values()) for c in self.classical.values()])),
                "conditions_ahead": float(np.mean([ahead(s, self.classical[key]) for key, s in success.items()]))}


def ahead(success: float, classical: dict[str, float]) -> bool:
    """Whether a policy's success beats each classical baseline that falls below 100% there; where none
    falls, whether it never falls either.

    >>> ahead(0.6, {"lqr": 0.38, "lqr_delay": 0.38}), ahead(1.0, {"lqr": 0.0, "lqr_delay": 1.0})
    (True, True)
    >>> ahead(0.9, {"lqr": 0.0, "lqr_delay": 1.0}), ahead(0.98, {"lqr": 1.0, "lqr_delay": 1.0})
    (True, False)
    """
    falling = [c for c in classical.values() if c < 1.0]
    return all(success > c for c in falling) if falling else success == 1.0
