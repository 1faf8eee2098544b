"""matplotlib figures of evaluate.py: trajectories, returns and regions of attraction."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from segway_gym.control.planar.evaluation import Rollouts  # noqa: E402


def trajectories(rollouts: dict[str, Rollouts], episode: int, path: Path) -> None:
    """phi(t), x(t) and u(t) of one episode (the same start) for every policy, on shared axes."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for name, r in rollouts.items():
        t = np.arange(1, r.max_steps + 1) * r.dt
        axes[0].plot(t, r.phi[episode], label=name)
        axes[1].plot(t, r.x[episode], label=name)
        axes[2].plot(t, r.torque[episode], label=name, linewidth=0.8)
    axes[0].set_ylabel("tilt φ (rad)")
    axes[1].set_ylabel("position x (m)")
    axes[2].set_ylabel("torque u (N·m)")
    axes[2].set_xlabel("time t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="black", linewidth=0.5)
    axes[0].legend(loc="upper right", ncol=len(rollouts))
    axes[0].set_title(f"Episode {episode}: every policy from the same start")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tracking(rollouts: dict[str, Rollouts], episode: int, path: Path) -> None:
    """A tracking task's command against what each policy did on one episode (the same start and commands):
    x_dot against v_cmd, or x against x_target, over the tilt."""
    first = next(iter(rollouts.values()))
    velocity = first.command_kind == "velocity"
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    t = np.arange(1, first.max_steps + 1) * first.dt
    axes[0].plot(t, first.command[episode], color="black", linewidth=2.2, alpha=0.35,
                 label="command v_cmd" if velocity else "target x_target")
    for name, r in rollouts.items():
        axes[0].plot(t, (r.x_dot if velocity else r.x)[episode], label=name)
        axes[1].plot(t, r.phi[episode], label=name)
    axes[0].set_ylabel("wheel speed x_dot (m/s)" if velocity else "position x (m)")
    axes[1].set_ylabel("tilt φ (rad)")
    axes[1].set_xlabel("time t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", ncol=len(rollouts) + 1)
    axes[0].set_title(f"Episode {episode}: every policy on the same {'commands' if velocity else 'targets'}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def returns(rollouts: dict[str, Rollouts], path: Path) -> None:
    """The distribution of episode returns for each policy."""
    names = list(rollouts)
    fig, ax = plt.subplots(figsize=(1.8 * len(names) + 3, 4.5))
    data = [rollouts[name].returns for name in names]
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(names) + 1), names)
    rng = np.random.default_rng(0)
    for i, values in enumerate(data, start=1):
        ax.scatter(i + rng.uniform(-0.15, 0.15, len(values)), values, s=8, alpha=0.5)
    ax.set_ylabel("episode return")
    ax.set_title(f"Returns over {len(data[0])} paired episodes (max {rollouts[names[0]].max_steps})")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def regions_of_attraction(maps: dict[str, np.ndarray], tilts: np.ndarray, tilt_rates: np.ndarray,
                          path: Path, linear: np.ndarray | None = None, limit: np.ndarray | None = None) -> None:
    """Success over the grid of initial (phi0, phi_dot0), one panel per policy, with the outlines of the
    linear estimate and the physical limit (segway_gym.control.planar.reachability) where given."""
    from matplotlib.lines import Line2D

    from segway_gym.control.planar.reachability import fraction_of_limit

    names = list(maps)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 4.6), squeeze=False, sharey=True)
    extent = (tilts[0], tilts[-1], tilt_rates[0], tilt_rates[-1])
    outlines = [(mask, style, label) for mask, style, label in
                ((limit, dict(colors="black", linewidths=1.8), "physical limit (proven recoverable)"),
                 (linear, dict(colors="navy", linewidths=1.4, linestyles="--"), "linear estimate"))
                if mask is not None and mask.any() and not mask.all()]
    for ax, name in zip(axes[0], names, strict=True):
        ax.imshow(maps[name], origin="lower", extent=extent, aspect="auto", cmap="RdYlGn", vmin=0, vmax=1,
                  interpolation="nearest")
        for mask, style, _ in outlines:
            ax.contour(tilts, tilt_rates, mask.astype(float), levels=[0.5], **style)
        title = f"{name}: {maps[name].mean():.0%} of the grid"
        if limit is not None and limit.any():
            title += f"\n{fraction_of_limit(maps[name], limit):.0%} of the limit"
        ax.set_title(title)
        ax.set_xlabel("initial tilt φ₀ (rad)")
    axes[0][0].set_ylabel("initial tilt rate φ̇₀ (rad/s)")
    if outlines:
        handles = [Line2D([], [], color=style["colors"], linestyle=style.get("linestyles", "-"), label=label)
                   for _, style, label in outlines]
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False)
    fig.suptitle("Region of attraction (green: balanced to the time limit, red: fell), x₀ = ẋ₀ = 0")
    fig.tight_layout(rect=(0, 0.06 if outlines else 0, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def robust_suite(suite: dict, path: Path) -> None:
    """Success against level, a panel per disturbance, a line per policy; the last panel: nominal and robust."""
    conditions = suite["conditions"]
    names = list(next(iter(suite["results"].values())))
    disturbances = list(dict.fromkeys(c["disturbance"] for c in conditions
                                      if c["disturbance"] not in ("nominal", "robust default")))
    columns = 3
    rows = int(np.ceil((len(disturbances) + 1) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(4.4 * columns, 3.3 * rows), squeeze=False)
    for ax, disturbance in zip(axes.flat, disturbances, strict=False):
        cells = [c for c in conditions if c["disturbance"] == disturbance]
        levels = [c["level"] for c in cells]
        for k, name in enumerate(names):  # styles differ, so that policies with equal success stay visible
            ax.plot(levels, [suite["results"][c["label"]][name]["success_rate"] for c in cells],
                    marker="osD^v<>"[k % 7], linestyle=("-", "--", ":", "-.")[k % 4], linewidth=2.5 - 0.4 * (k % 4),
                    markersize=7 - k % 4, label=name)
        ax.set_title(disturbance)
        ax.set_xlabel(f"level ({cells[0]['unit']})")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    ax = axes.flat[len(disturbances)]
    fixed = ["nominal", "robust default"]
    width = 0.8 / len(names)
    for k, name in enumerate(names):
        ax.bar(np.arange(len(fixed)) + k * width, [suite["results"][label][name]["success_rate"] for label in fixed],
               width, label=name)
    ax.set_xticks(np.arange(len(fixed)) + 0.4 - width / 2, fixed)
    ax.set_ylim(0, 1.05)
    ax.set_title("nominal and the robust default")
    for extra in axes.flat[len(disturbances) + 1:]:
        extra.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("success")
    axes.flat[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"Robustness: success over {suite['episodes']} fixed-seed episodes per condition "
                 "(baselines designed for the nominal machine)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
