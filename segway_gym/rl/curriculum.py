"""A curriculum over the sensor: training starts at the task's noise and tilt bias and grows them in stages.

Training can start where the task is easy and meet the harder sensor later. In
docs/results.md ("Trained for the hard conditions") it held a ±0.2 rad bias (grown from ±0.02) once the training
starts were wide, but so did training on the wide starts alone, and no noise
curriculum made PPO robust to 50x noise; the packaged files use none. The
hyperparameter file's ``train.py`` section names the levels to reach and when::

    train.py:
      SegwayRobust-v0:
        curriculum: {obs_noise: [0.0, 0.09, 0.6, 0.6], tilt_bias: 0.2, until: 0.5, stages: 20}

The levels move linearly from the training env's (the task's with
``train_env_kwargs``) to these, in ``stages`` equal steps, the last one reached
at ``until`` (a fraction of ``n_timesteps``), and stay there. Evaluations keep
the task's own levels. The stage follows from the step count alone, so a resumed
run picks up at the same levels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from segway_gym.envs.planar.task import SegwayTask
from segway_gym.sim.validation import integer, number, numbers

LEVEL_KEYS = ("obs_noise", "tilt_bias")
"""What a curriculum may grow: :meth:`segway_gym.envs.planar.task.SegwayTask.with_sensor`'s arguments."""
KEYS = (*LEVEL_KEYS, "until", "stages")


@dataclass(frozen=True)
class SensorCurriculum:
    """The sensor levels at each point of a training run of ``total_steps`` env steps.

    >>> task = SegwayTask.from_kwargs(obs_noise=[0, 0.003, 0.02, 0.02], tilt_bias=0.02)
    >>> c = SensorCurriculum.from_spec({"tilt_bias": 0.2, "until": 0.5, "stages": 4}, task, total_steps=1000)
    >>> [c.stage(steps) for steps in (0, 124, 125, 499, 500, 1000)]
    [0, 0, 1, 3, 4, 4]
    >>> round(c.levels(2)["tilt_bias"], 3), c.levels(2)["obs_noise"]
    (0.11, [0.0, 0.003, 0.02, 0.02])
    """

    start: dict
    end: dict
    total_steps: int
    until: float = 1.0
    stages: int = 20

    @classmethod
    def from_spec(cls, spec: dict, train_task: SegwayTask, total_steps: int) -> SensorCurriculum:
        """The curriculum of a config's ``curriculum`` mapping, from ``train_task``'s levels; ValueError
        names what is wrong (an unknown key, a bad level, a change the envs cannot make)."""
        if not isinstance(spec, dict) or not spec:
            raise ValueError(f"curriculum must be a mapping of {', '.join(KEYS)}, got {spec!r}")
        unknown = sorted(set(spec) - set(KEYS))
        if unknown:
            raise ValueError(f"curriculum: unknown key {unknown[0]!r}; it takes {', '.join(KEYS)}")
        if not set(spec) & set(LEVEL_KEYS):
            raise ValueError(f"curriculum must name a level to grow: {' or '.join(LEVEL_KEYS)}")
        sensor = train_task.sensor
        start = {"obs_noise": list(sensor.obs_noise), "tilt_bias": sensor.tilt_bias}
        end = {"obs_noise": list(numbers("curriculum obs_noise", spec.get("obs_noise", sensor.obs_noise), 4,
                                         0.0, 1e3)),
               "tilt_bias": number("curriculum tilt_bias", spec.get("tilt_bias", sensor.tilt_bias), 0.0, 1.0,
                                   unit="rad")}
        train_task.with_sensor(**end)  # the envs must be able to take the last stage
        until = number("curriculum until", spec.get("until", 1.0), 0.0, 1.0)
        if until <= 0.0:
            raise ValueError(f"curriculum until must be a fraction of the training in (0, 1], got {until}")
        return cls(start, end, integer("total_steps", total_steps), until,
                   integer("curriculum stages", spec.get("stages", 20), 1, 10_000))

    def stage(self, steps: int) -> int:
        """The stage after ``steps`` env steps: 0 (the training env's own levels) to ``stages`` (the end)."""
        return min(self.stages, math.floor(steps / (self.until * self.total_steps) * self.stages))

    def levels(self, stage: int) -> dict:
        """The sensor levels of ``stage``: ``set_sensor``'s keyword arguments."""
        share = stage / self.stages
        noise = (1 - share) * np.asarray(self.start["obs_noise"]) + share * np.asarray(self.end["obs_noise"])
        bias = (1 - share) * self.start["tilt_bias"] + share * self.end["tilt_bias"]
        return {"obs_noise": [float(v) for v in noise], "tilt_bias": float(bias)}
