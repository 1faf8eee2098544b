"""Paired, batched evaluation of policies on the Segway envs, and the metrics evaluate.py reports.

A policy here is any callable from a (N, 4 + k) float32 batch of observations
to (N, 1) actions: the controllers of :mod:`segway_gym.control.planar.controllers` or
a wrapped SB3 model. A policy with an ``observation_size`` sees only that many
leading columns (a model trained without observed actions, say); one with a
``reset(num_envs)`` is reset before each batch. All N episodes run at once in
one :class:`SegwayVectorEnv`, from start states drawn from the seed and with
the env's own draws (machines, biases, pushes, noise) seeded too, so every
policy meets the same starts and the same machines.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from segway_gym.control.common import add_lqr_ratios, designed_for
from segway_gym.control.planar.baselines import baseline
from segway_gym.control.planar.controllers import Policy
from segway_gym.envs.core.contract import MAX_EPISODE_STEPS
from segway_gym.envs.planar.reward import COST_TERMS
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.planar.vector import SegwayVectorEnv

SETTLING_BAND = 0.01
"""rad: the tilt has settled once ``|phi|`` stays within this band (about 0.6°) to the episode's end."""

METRICS = ("success_rate", "mean_return", "std_return", "mean_length", "mean_cost", "rms_tilt",
           "rms_torque", "max_abs_x", "settling_time")

TRACKING_BANDS = {"velocity": 0.1, "position": 0.05}
"""m/s and m: a tracking task has reached its command once the error stays within this band (until the
next command)."""

TRACKING_METRICS = ("rms_tracking_error", "reached", "reach_time", "overshoot", "final_error")

ROA_GRID = 41
"""Points per axis of the region-of-attraction map (evaluate.py's ``--roa-grid``)."""
ROA_MAX_RATE = 2.5
"""rad/s: the map spans ±this tilt rate (``--roa-max-rate``), and ±the task's tilt limit in tilt."""


@dataclass
class Rollouts:
    """Per-episode records of a batch: arrays (episodes, steps), NaN after each episode's end."""

    dt: float
    max_steps: int
    x: np.ndarray
    phi: np.ndarray
    torque: np.ndarray  # N·m
    reward: np.ndarray
    cost: np.ndarray
    lengths: np.ndarray  # steps until termination or the limit
    cost_term_sums: np.ndarray | None = None  # (episodes, len(COST_TERMS)): each term summed over the episode
    x_dot: np.ndarray | None = None  # m/s
    command: np.ndarray | None = None  # a tracking task's command in force during each step (m/s or m)
    command_kind: str | None = None  # "velocity" or "position" (None: no command)

    @property
    def returns(self) -> np.ndarray:
        return np.nansum(self.reward, axis=1)

    @property
    def success(self) -> np.ndarray:
        return self.lengths >= self.max_steps


def start_states(env_kwargs: dict, episodes: int, seed: int) -> np.ndarray:
    """``episodes`` start states from the env's reset distribution, reproducible from ``seed``."""
    return SegwayTask.from_kwargs(**env_kwargs).sample_start(np.random.default_rng(seed), episodes)


def rollout(policy: Policy, env_kwargs: dict, starts: np.ndarray, max_steps: int = MAX_EPISODE_STEPS,
            progress: Callable[[int], None] | None = None, seed: int = 0) -> Rollouts:
    """Run one episode from each start, all in one batch, recording the true state until each ends.

    ``seed`` seeds the env's own draws: the same seed gives every policy the same machines, biases and
    first pushes (later noise and pushes follow the same stream until an episode ends).
    """
    episodes = len(starts)
    env = SegwayVectorEnv(num_envs=episodes, max_episode_steps=max_steps, **env_kwargs)
    kind = env.task.commands.kind
    obs, _ = env.reset(seed=seed, options={"state": starts})
    if hasattr(policy, "for_task"):  # a policy that designs itself for the task, as lqg does (FilteredPolicy)
        policy = policy.for_task(designed_for(env_kwargs))
    if hasattr(policy, "reset"):
        policy.reset(episodes)
    columns = getattr(policy, "observation_size", obs.shape[1])
    shape = (episodes, max_steps)
    names = ("x", "phi", "x_dot", "torque", "reward", "cost") + (("command",) if kind else ())
    records = {name: np.full(shape, np.nan) for name in names}
    lengths = np.zeros(episodes, dtype=np.int64)
    term_sums = np.zeros((episodes, len(COST_TERMS)))
    running = np.ones(episodes, dtype=bool)
    for t in range(max_steps):
        actions = np.asarray(policy(obs[:, :columns]), dtype=np.float32).reshape(episodes, 1)
        obs, reward, terminated, truncated, info = env.step(actions)
        state = env.state  # what the machine did, not what its sensors read
        records["x"][running, t] = state[running, 0]
        records["phi"][running, t] = state[running, 1]
        records["x_dot"][running, t] = state[running, 2]
        if kind:
            records["command"][running, t] = info["command"][running]
        records["torque"][running, t] = info["torque"][running]
        records["reward"][running, t] = reward[running]
        records["cost"][running, t] = info["cost"][running]
        for i, term in enumerate(COST_TERMS):
            term_sums[running, i] += info[term][running]
        lengths[running] += 1
        running &= ~(terminated | truncated)
        if progress is not None:
            progress(1)
        if not running.any():
            break
    env.close()
    return Rollouts(env.dt, max_steps, lengths=lengths, cost_term_sums=term_sums, command_kind=kind, **records)


def settling_times(rollouts: Rollouts, band: float = SETTLING_BAND) -> np.ndarray:
    """Seconds until ``|phi|`` enters ``band`` for good; NaN for episodes that fall or never settle."""
    outside = np.abs(rollouts.phi) > band
    outside[np.isnan(rollouts.phi)] = False
    ever_outside = outside.any(axis=1)
    last_outside = np.where(ever_outside, rollouts.max_steps - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
    times = (last_outside + 1) * rollouts.dt
    settled = rollouts.success & (last_outside < rollouts.max_steps - 1)
    return np.where(settled, times, np.nan)


def tracking_metrics(rollouts: Rollouts) -> dict[str, float]:
    """How a policy follows a tracking task's commands (empty without one), over every episode:

    * ``rms_tracking_error``: RMS of x_dot - v_cmd (m/s) or x - x_target (m), over every step taken;
    * ``reached``: the share of the commands whose error entered :data:`TRACKING_BANDS` and stayed there
      until the next one (a steady-state error wider than the band never reaches);
    * ``reach_time``: s from each new command until then (the mean over the commands reached; the
      episode's first command counts from the start);
    * ``overshoot``: how far past each new command the tracked quantity went (m/s or m, the mean over commands);
    * ``final_error``: ``|error|`` at each successful episode's last step (the mean).

    A command is new where it changes; a ramp's steps count as one change, reached from the ramp's end.
    """
    if rollouts.command is None:
        return {}
    tracked = rollouts.x_dot if rollouts.command_kind == "velocity" else rollouts.x
    band = TRACKING_BANDS[rollouts.command_kind]
    error = tracked - rollouts.command
    reach, overshoot, final, commands_seen = [], [], [], 0
    for episode in range(len(error)):
        length = int(rollouts.lengths[episode])
        command, values = rollouts.command[episode, :length], tracked[episode, :length]
        changed = set((np.flatnonzero(np.abs(np.diff(command)) > 1e-12) + 1).tolist())
        # Segments: from each steady command's first step to the next change; the ramp between is the transition.
        boundaries = [0, *sorted(k for k in changed if k - 1 not in changed), length]
        for begin, end in zip(boundaries[:-1], boundaries[1:], strict=True):
            steady = begin + int(np.argmax(np.abs(np.diff(command[begin:end], append=command[end - 1])) <= 1e-12))
            before = values[begin - 1] if begin > 0 else values[0]
            target = command[end - 1]
            direction = np.sign(target - before)
            overshoot.append(max(0.0, float(np.max(direction * (values[begin:end] - target))))
                             if direction else 0.0)
            commands_seen += 1
            outside = np.flatnonzero(np.abs(values[steady:end] - target) > band)
            if len(outside) == 0:
                reach.append((steady - begin) * rollouts.dt)
            elif outside[-1] < end - steady - 1:  # inside the band from some step to the segment's end
                reach.append((steady + outside[-1] + 1 - begin) * rollouts.dt)
        if rollouts.success[episode]:
            final.append(abs(float(error[episode, length - 1])))
    return {
        "rms_tracking_error": float(np.sqrt(np.nanmean(error**2))),
        "reached": len(reach) / commands_seen if commands_seen else float("nan"),
        "reach_time": float(np.mean(reach)) if reach else float("nan"),
        "overshoot": float(np.mean(overshoot)) if overshoot else float("nan"),
        "final_error": float(np.mean(final)) if final else float("nan"),
    }


def summarize(rollouts: Rollouts) -> dict[str, float]:
    """The metrics of :data:`METRICS` over a batch of episodes, and the per-step mean of each cost term.

    The cost terms (``cost_tilt``, ``cost_position``, ...: :data:`~segway_gym.envs.planar.reward.COST_TERMS`) add
    up to ``mean_cost`` and show where a policy pays: a policy that parks away from x = 0, say,
    pays in ``cost_position``.
    """
    returns = rollouts.returns
    settle = settling_times(rollouts)
    terms = {}
    if rollouts.cost_term_sums is not None:
        per_step = rollouts.cost_term_sums.sum(axis=0) / max(int(rollouts.lengths.sum()), 1)
        terms = {term: float(value) for term, value in zip(COST_TERMS, per_step, strict=True)}
    return {
        "success_rate": float(rollouts.success.mean()),
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "mean_length": float(rollouts.lengths.mean()),
        "mean_cost": float(np.nanmean(rollouts.cost)),  # per step, over every step taken
        "rms_tilt": float(np.sqrt(np.nanmean(rollouts.phi**2))),
        "rms_torque": float(np.sqrt(np.nanmean(rollouts.torque**2))),
        "max_abs_x": float(np.nanmax(np.abs(rollouts.x))),
        "settling_time": float(np.nanmean(settle)) if np.isfinite(settle).any() else float("nan"),
        **tracking_metrics(rollouts),
        **terms,
    }


REPORTED = ("success_rate", "mean_return", "mean_cost", "cost_ratio_to_lqr", "return_ratio_to_lqr", "rms_tilt",
            "max_abs_x", "settling_time")
"""What a shipped planar agent's manifest records of its evaluation (:mod:`segway_gym.rl.shipping`)."""


def score_against_lqr(policy: Policy, env_kwargs: dict, episodes: int, seed: int) -> dict[str, float]:
    """:func:`summarize` of ``policy`` on ``episodes`` starts drawn from ``seed``, with its ratios to LQR on the
    same starts (:func:`add_lqr_ratios`)."""
    starts = start_states(env_kwargs, episodes, seed)
    lqr = summarize(rollout(baseline("lqr", env_kwargs), env_kwargs, starts, seed=seed))
    return add_lqr_ratios(summarize(rollout(policy, env_kwargs, starts, seed=seed)), lqr)


def roa_axes(task: SegwayTask, grid: int = ROA_GRID, max_rate: float = ROA_MAX_RATE) -> tuple[np.ndarray, np.ndarray]:
    """The map's tilts (across the tilt limit) and tilt rates (across ±``max_rate``), ``grid`` points each."""
    return (np.linspace(-task.tilt_limit, task.tilt_limit, grid), np.linspace(-max_rate, max_rate, grid))


def region_of_attraction(policy: Policy, env_kwargs: dict, tilts: np.ndarray, tilt_rates: np.ndarray,
                         max_steps: int = MAX_EPISODE_STEPS, seed: int = 0) -> np.ndarray:
    """Success (bool, shape (len(tilt_rates), len(tilts))) from each (phi0, phi_dot0), x = x_dot = 0.

    The whole grid is one batched run.
    """
    phi0, phi_dot0 = np.meshgrid(tilts, tilt_rates)
    starts = np.zeros((phi0.size, 4))
    starts[:, 1], starts[:, 3] = phi0.ravel(), phi_dot0.ravel()
    return rollout(policy, env_kwargs, starts, max_steps, seed=seed).success.reshape(phi0.shape)
