"""Paired, batched evaluation of policies on the two-wheeled envs (SegwayTurn-v0, SegwayPath-v0).

As for the planar envs (:mod:`segway_gym.control.planar.evaluation`), all episodes of a
policy run at once in one :class:`~segway_gym.envs.TwoWheelVectorEnv` seeded
with ``seed``, so every policy meets the same starts, commands and paths. A
policy is a callable from an (N, C) batch of observations to (N, 2) actions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from segway_gym.control.planning import SOLVER_METRICS, plans, solver_metrics
from segway_gym.envs.core.contract import MAX_EPISODE_STEPS
from segway_gym.envs.two_wheel.vector import TwoWheelVectorEnv

METRICS = ("success_rate", "mean_return", "mean_cost", "rms_tilt", "rms_speed_error", "rms_yaw_rate_error",
           "rms_cross_track", "max_cross_track", "rms_heading_error", "mean_progress", "rms_torque")
"""The columns of the table; the yaw-rate error is the riding task's, the cross-track and heading errors and the
progress (m along the path at the episode's end) the path task's (NaN for the other). RMS over every step of
every episode; the max is the largest absolute cross-track error of any step."""

HEADERS = {"success_rate": "success", "mean_return": "return", "mean_cost": "cost / step", "rms_tilt": "rms pitch",
           "rms_speed_error": "rms speed err", "rms_yaw_rate_error": "rms yaw-rate err",
           "rms_cross_track": "rms cross-track", "max_cross_track": "max cross-track",
           "rms_heading_error": "rms heading err", "mean_progress": "progress (m)", "rms_torque": "rms torque",
           "mpc_fallbacks": "fallbacks", "solve_ms_median": "solve (ms)", "solve_ms_p99": "p99 (ms)"}


@dataclass
class FloorRollouts:
    """Per-episode records (episodes, steps), NaN after each episode's end, and the paths (path task)."""

    goal: str
    x: np.ndarray
    y: np.ndarray
    pitch: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    speed_error: np.ndarray
    yaw_rate_error: np.ndarray
    cross_track: np.ndarray
    heading_error: np.ndarray
    torque: np.ndarray  # N·m, the root mean square of the two wheels'
    progress: np.ndarray  # (episodes,): m along the path at the end
    lengths: np.ndarray
    paths: np.ndarray | None
    max_steps: int


def rollout(policy, env_kwargs: dict, episodes: int, seed: int, max_steps: int = MAX_EPISODE_STEPS) -> FloorRollouts:
    """One episode per env of a batch of ``episodes``, seeded by ``seed``, recording until each ends."""
    envs = TwoWheelVectorEnv(episodes, max_episode_steps=max_steps + 1, **env_kwargs)
    obs, _ = envs.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset(episodes)
    task = envs.task
    records = {name: np.full((episodes, max_steps), np.nan) for name in
               ("x", "y", "pitch", "reward", "cost", "speed_error", "yaw_rate_error", "cross_track", "heading_error",
                "torque")}
    paths = envs.paths
    alive = np.ones(episodes, dtype=bool)
    lengths = np.full(episodes, max_steps)
    progress = np.zeros(episodes)
    for step in range(max_steps):
        obs, reward, terminated, _, info = envs.step(policy(obs))
        state = envs.state
        values = {"x": state[:, 0], "y": state[:, 1], "pitch": state[:, 3], "reward": reward, "cost": info["cost"],
                  "torque": np.sqrt(0.5 * (info["left_torque"] ** 2 + info["right_torque"] ** 2))}
        if task.goal == "ride":
            values["speed_error"] = state[:, 4] - info["speed_command"]
            values["yaw_rate_error"] = state[:, 5] - info["yaw_rate_command"]
        else:
            values["speed_error"] = state[:, 4] - task.path.path_speed
            values["cross_track"], values["heading_error"] = obs[:, 4], obs[:, 5]
            progress[alive] = info["progress"][alive]
        for name, value in values.items():
            records[name][alive, step] = value[alive]
        ended = alive & terminated
        lengths[ended] = step + 1
        alive &= ~terminated
        if not alive.any():
            break
    return FloorRollouts(task.goal, **records, progress=progress, lengths=lengths, paths=paths, max_steps=max_steps)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(values ** 2))) if np.isfinite(values).any() else float("nan")


def summarize(rollouts: FloorRollouts) -> dict[str, float]:
    riding = rollouts.goal == "ride"
    return {"success_rate": float(np.mean(rollouts.lengths >= rollouts.max_steps)),
            "mean_return": float(np.nansum(rollouts.reward, axis=1).mean()),
            "mean_cost": float(np.nanmean(rollouts.cost)),
            "rms_tilt": _rms(rollouts.pitch), "rms_speed_error": _rms(rollouts.speed_error),
            "rms_yaw_rate_error": _rms(rollouts.yaw_rate_error) if riding else float("nan"),
            "rms_cross_track": float("nan") if riding else _rms(rollouts.cross_track),
            "max_cross_track": float("nan") if riding else float(np.nanmax(np.abs(rollouts.cross_track))),
            "rms_heading_error": float("nan") if riding else _rms(rollouts.heading_error),
            "mean_progress": float("nan") if riding else float(rollouts.progress.mean()),
            "rms_torque": _rms(rollouts.torque)}


def evaluate(policies: dict, env_id: str, env_kwargs: dict, episodes: int, seed: int):
    """``(results, rollouts)``: every policy's metrics on the same ``episodes`` seeded episodes; a planning policy's
    (``mpc``) also its solver's (:func:`~segway_gym.control.planning.solver_metrics`) and, where ``lqr`` is among
    the policies, its ratios to LQR's."""
    rollouts, metrics = {}, {}
    for name, policy in policies.items():
        rollouts[name] = rollout(policy, env_kwargs, episodes, seed)
        metrics[name] = {**summarize(rollouts[name]), **solver_metrics(policy)}
    if "lqr" in policies:
        for name in [name for name, policy in policies.items() if plans(policy)]:
            metrics[name] = add_lqr_ratios(metrics[name], metrics["lqr"])
    results = {"env_id": env_id, "env_kwargs": env_kwargs, "episodes": episodes, "seed": seed, "policies": metrics}
    return results, rollouts


TASK_RATIOS = {"rms_cross_track": "rms_cross_track_ratio_to_lqr", "mean_progress": "distance_ratio_to_lqr",
               "rms_yaw_rate_error": "rms_yaw_rate_error_ratio_to_lqr"}
"""Each floor task's own measure of how well it is done, and its name relative to LQR's (with pure pursuit on a
path): the error to the path and the distance along it in the episode, or the yaw-rate error when riding."""


def add_lqr_ratios(metrics: dict[str, float], lqr_metrics: dict[str, float]) -> dict[str, float]:
    """The planar ratios of return and cost (:func:`~segway_gym.control.common.add_lqr_ratios`), and those of
    :data:`TASK_RATIOS` that the task has (finite for both), relative to LQR's on the same episodes."""
    from segway_gym.control.common import add_lqr_ratios as return_and_cost

    ratios = return_and_cost(metrics, lqr_metrics)
    for key, name in TASK_RATIOS.items():
        ours, theirs = metrics.get(key, float("nan")), lqr_metrics.get(key, float("nan"))
        if np.isfinite(ours) and np.isfinite(theirs) and theirs != 0:
            ratios[name] = ours / theirs
    return ratios


def score_against_lqr(policy, env_kwargs: dict, episodes: int, seed: int) -> dict[str, float]:
    """:func:`summarize` of ``policy`` on ``episodes`` episodes seeded by ``seed``, with its ratios to the
    two-wheeled LQR on the same episodes (:func:`add_lqr_ratios`)."""
    from segway_gym.control.two_wheel.baselines import two_wheel_baseline

    lqr = summarize(rollout(two_wheel_baseline("lqr", env_kwargs), env_kwargs, episodes, seed))
    return add_lqr_ratios(summarize(rollout(policy, env_kwargs, episodes, seed)), lqr)


TWO_WHEEL_REPORTED = ("success_rate", "mean_return", "mean_cost", "cost_ratio_to_lqr", "return_ratio_to_lqr",
                      "rms_tilt", "rms_speed_error", "rms_yaw_rate_error", "rms_cross_track", "max_cross_track",
                      "rms_heading_error", "mean_progress")
"""What a shipped two-wheeled agent's manifest records of its evaluation (those of them its task has)."""


def shown_metrics(results: dict) -> list[str]:
    """The metrics of the results' task (those that are not NaN for every policy)."""
    values = list(results["policies"].values())
    return [m for m in METRICS + SOLVER_METRICS if any(np.isfinite(v.get(m, np.nan)) for v in values)]


def _cell(metric: str, value: float | None) -> str:
    if value is None or not np.isfinite(value):
        return "–"
    return f"{100 * value:.0f}%" if metric == "success_rate" else f"{value:.4g}"


def markdown(results: dict) -> str:
    shown = shown_metrics(results)
    lines = [f"# {results['env_id']}: {results['episodes']} episodes, seed {results['seed']}", "",
             "| policy | " + " | ".join(HEADERS[m] for m in shown) + " |", "|---" * (len(shown) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(_cell(m, v.get(m)) for m in shown) + " |"
              for name, v in results["policies"].items()]
    return "\n".join(lines) + "\n"


def print_table(results: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    shown = shown_metrics(results)
    table = Table(title=f"{results['env_id']}: {results['episodes']} episodes, seed {results['seed']}")
    table.add_column("policy", style="bold")
    for metric in shown:
        table.add_column(HEADERS[metric], justify="right")
    for name, values in results["policies"].items():
        table.add_row(name, *(_cell(m, values.get(m)) for m in shown))
    Console(width=160).print(table)


def write(results: dict, rollouts: dict, out: Path, plot: bool = True) -> list[str]:
    """results.json and results.md in ``out``, and floor.png (the first episodes' tracks on the floor)."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.json", "w") as handle:
        json.dump(results, handle, indent=2, allow_nan=True)
    (out / "results.md").write_text(markdown(results))
    written = ["results.json", "results.md"]
    if plot:
        floor_plot(rollouts, out / "floor.png")
        written.append("floor.png")
    return written


def floor_plot(rollouts: dict, path: Path, episodes: int = 4) -> None:
    """The first ``episodes`` episodes' tracks on the floor, a panel per episode, every policy in each (and the
    path, on the path task)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(rollouts.values()))
    shown = min(episodes, len(first.lengths))
    figure, axes = plt.subplots(1, shown, figsize=(4 * shown, 4), squeeze=False)
    for k, axis in enumerate(axes[0]):
        if first.paths is not None:
            axis.plot(first.paths[k, :, 0], first.paths[k, :, 1], color="0.75", lw=6, label="path")
        for name, r in rollouts.items():
            axis.plot(r.x[k], r.y[k], lw=1.5, label=name)
            end = r.lengths[k] - 1
            if r.lengths[k] < r.max_steps:
                axis.plot(r.x[k, end], r.y[k, end], "x", color="black")
        if first.paths is not None:  # the part of the path the episode reached, with a margin
            xs = np.concatenate([r.x[k][np.isfinite(r.x[k])] for r in rollouts.values()])
            ys = np.concatenate([r.y[k][np.isfinite(r.y[k])] for r in rollouts.values()])
            axis.set_xlim(xs.min() - 1, xs.max() + 1)
            axis.set_ylim(ys.min() - 1, ys.max() + 1)
        axis.set_aspect("equal", adjustable="box")
        axis.set_title(f"episode {k}")
        axis.set_xlabel("x (m)")
        axis.set_ylabel("y (m)")
        axis.grid(alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def write_videos(policies: dict, env_id: str, env_kwargs: dict, seed: int, out: Path, every: int = 4) -> list[str]:
    """A GIF of episode 0 (the env seeded with ``seed``: the batch's first episode) per policy, every
    ``every``-th frame (:func:`segway_gym.control.common.write_gif`)."""
    import gymnasium as gym

    from segway_gym.control.common import write_gif

    written = []
    for name, policy in policies.items():
        env = gym.make(env_id, render_mode="rgb_array", **env_kwargs)
        obs, _ = env.reset(seed=seed)
        write_gif(env, obs, policy, out / f"video_{name}.gif", every)
        written.append(f"video_{name}.gif")
    return written
