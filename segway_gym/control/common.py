"""What the control of every family shares: discretisation, the actions a known delay holds, what a baseline
is designed for, the ratios to LQR, the robustness suite's cells and table, and an episode's GIF."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from segway_gym.envs.core.contract import MAX_EPISODE_STEPS
from segway_gym.sim import filtering

SUITE_METRICS = ("success_rate", "mean_return", "mean_cost")
"""What the suite keeps of each policy in each condition."""
TILT_BIASES = (0.02, 0.05, 0.1, 0.2)
"""The tilt bias axis's levels, rad; the last also bounds the bias of a scaled sensor
(:func:`segway_gym.control.planar.suite.scaled_sensor`)."""
MACHINE_KEYS = ("params", "param_ranges")
"""The keyword arguments that describe the machine itself, which the classical baselines do not know."""


class ActionsInFlight:
    """The actions a delay of ``delay`` whole steps still holds, per env of a batch, newest first: what a
    controller that knows what it commanded remembers. ``push`` adds this step's actions and gives the
    commands the motors get during it (the oldest in flight; this step's own without a delay). One action per
    env (``values`` (N, delay)), or ``action_size`` of them (``values`` (N, delay, action_size): both wheels).

    >>> queue = ActionsInFlight(delay=2, num_envs=1)
    >>> [float(queue.push(np.array([a]))[0]) for a in (0.1, 0.2, 0.3)]
    [0.0, 0.0, 0.1]
    """

    def __init__(self, delay: int, num_envs: int = 1, action_size: int | None = None):
        self.delay, self.action_size = int(delay), action_size
        self.reset(num_envs)

    def reset(self, num_envs: int = 1) -> None:
        shape = (num_envs, self.delay) + (() if self.action_size is None else (self.action_size,))
        self.values = np.zeros(shape)  # a_{t-1} ... a_{t-delay}

    def restart(self, mask: np.ndarray) -> None:
        """New episodes where ``mask`` is true: nothing in flight there."""
        self.values[mask] = 0.0

    def push(self, actions: np.ndarray) -> np.ndarray:
        self.values, command = filtering.shift(self.values, np.asarray(actions, dtype=np.float64))
        return command


def designed_for(env_kwargs: dict) -> dict:
    """What a classical baseline is designed for under ``env_kwargs``: all of it but the machine itself."""
    return {k: v for k, v in env_kwargs.items() if k not in MACHINE_KEYS}


def discretize(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: expm([[A, B], [0, 0]]·dt) = [[Ad, Bd], [0, I]]."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    exp = scipy.linalg.expm(block * dt)
    return exp[:n, :n], exp[:n, n:]


def add_lqr_ratios(metrics: dict[str, float], lqr_metrics: dict[str, float]) -> dict[str, float]:
    """Return and cost relative to LQR on the same starts (1.0 = as good as LQR)."""
    return {
        **metrics,
        "return_ratio_to_lqr": metrics["mean_return"] / lqr_metrics["mean_return"],
        "cost_ratio_to_lqr": metrics["mean_cost"] / lqr_metrics["mean_cost"],
    }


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

    @property
    def key(self) -> str:
        """The label as a column name: ``IMU noise 50 × robust`` is ``imu_noise_50_robust``."""
        return re.sub(r"[^0-9a-z]+", "_", self.label.lower()).strip("_")

    def env_kwargs_on(self, base_kwargs: dict, observe_actions: int = 0) -> dict:
        """The env keyword arguments of this condition over ``base_kwargs`` (the task's own settings), showing
        at least ``observe_actions`` past actions (as many as a policy was trained to see)."""
        kwargs = {**base_kwargs, **self.env_kwargs}
        kwargs["observe_actions"] = max(observe_actions, kwargs.get("observe_actions", 0))
        return kwargs


def suite_table(suite: dict) -> str:
    """The suite as a markdown table: a row per condition, success / return / cost per step per policy."""
    names = list(next(iter(suite["results"].values())))
    lines = ["| condition | " + " | ".join(f"{n} success | {n} return | {n} cost/step" for n in names) + " |",
             "|---" * (1 + 3 * len(names)) + "|"]
    for label, row in suite["results"].items():
        row_cells = []
        for name in names:
            m = row[name]
            row_cells += [f"{m['success_rate']:.0%}", f"{m['mean_return']:.1f}", f"{m['mean_cost']:.4f}"]
        lines.append(f"| {label} | " + " | ".join(row_cells) + " |")
    return "\n".join(lines)


def write_gif(env, obs, policy, path: Path, every: int = 4, max_steps: int = MAX_EPISODE_STEPS) -> None:
    """The episode ``policy`` rides from ``obs`` (``env`` just reset, with ``rgb_array`` rendering) as a GIF at
    ``path``: every ``every``-th frame and the last, at most ``max_steps`` steps, each frame shown for the
    ``every`` steps it stands for (25 fps at the envs' 10 ms); closes ``env``."""
    import imageio.v2 as imageio

    if hasattr(policy, "reset"):
        policy.reset(1)
    columns = getattr(policy, "observation_size", len(obs))
    frames = [env.render()]
    for step in range(1, max_steps + 1):
        obs, _, terminated, truncated, _ = env.step(policy(obs[None, :columns])[0])
        if step % every == 0 or terminated or truncated:
            frames.append(env.render())
        if terminated or truncated:
            break
    env.close()
    # imageio's GIF writer (pillow) takes each frame's duration in milliseconds.
    imageio.mimsave(path, frames, duration=1000.0 * every * env.unwrapped.dt, loop=0)
