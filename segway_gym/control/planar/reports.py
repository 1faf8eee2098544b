"""The tables and files of an evaluation and of the robustness suite: what ``segway-gym evaluate`` prints and writes.

An evaluation's ``results`` is ``{"env_id", "env_kwargs", "episodes", "seed",
"policies": {name: metrics}}`` (and ``"roa"`` where the map was drawn); it is
written as ``results.json``, ``results.csv`` and ``results.md``, with the
columns of :data:`~segway_gym.control.planar.evaluation.METRICS`, the ratios to LQR and
a tracking task's own columns. The suite's result (:func:`~segway_gym.control.planar.suite.run_suite`)
is written as ``robust.json``, ``robust.csv``, ``robust.md`` and ``robust.png``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from segway_gym.control.common import SUITE_METRICS, suite_table
from segway_gym.control.planar.evaluation import METRICS
from segway_gym.control.planning import SOLVER_METRICS
from segway_gym.envs.planar.reward import COST_TERMS

HEADERS = {
    "success_rate": ("success", "{:.0%}"), "mean_return": ("return", "{:.2f}"), "std_return": ("± std", "{:.2f}"),
    "mean_length": ("length", "{:.0f}"), "mean_cost": ("cost/step", "{:.5f}"), "rms_tilt": ("RMS φ (rad)", "{:.4f}"),
    "rms_torque": ("RMS u (N·m)", "{:.2f}"), "max_abs_x": ("max abs x (m)", "{:.3f}"),
    "settling_time": ("settle (s)", "{:.2f}"),
}
"""How each of :data:`~segway_gym.control.planar.evaluation.METRICS` is headed and formatted in a table."""

COLUMNS = [(key, *HEADERS[key]) for key in METRICS] + [
    ("return_ratio_to_lqr", "return/LQR", "{:.4f}"), ("cost_ratio_to_lqr", "cost/LQR", "{:.3f}")]
"""(key, header, format) of every evaluation table's columns: the metrics, then the ratios to LQR."""

TRACKING_COLUMNS = {
    "velocity": [("rms_tracking_error", "RMS speed error (m/s)", "{:.3f}"), ("reached", "reached", "{:.0%}"),
                 ("reach_time", "reach (s)", "{:.2f}"),
                 ("overshoot", "overshoot (m/s)", "{:.3f}"), ("final_error", "final error (m/s)", "{:.3f}")],
    "position": [("rms_tracking_error", "RMS distance (m)", "{:.3f}"), ("reached", "arrived", "{:.0%}"),
                 ("reach_time", "arrive (s)", "{:.2f}"),
                 ("overshoot", "overshoot (m)", "{:.3f}"), ("final_error", "final distance (m)", "{:.4f}")],
}
"""The columns a tracking task adds (:func:`segway_gym.control.planar.evaluation.tracking_metrics`), by its command."""

SOLVER_COLUMNS = [(key, header, fmt) for key, (header, fmt) in zip(SOLVER_METRICS, (
    ("fallbacks", "{:.0f}"), ("solve (ms)", "{:.2f}"), ("p99 (ms)", "{:.2f}")), strict=True)]
"""The columns of a table with a planning controller in it (``mpc``,
:class:`~segway_gym.control.planar.mpc.SolveStats`): its solves that fell back to LQR, and the median and 99th
percentile of its solve times."""


def columns(results: dict) -> list[tuple[str, str, str]]:
    """The table's columns: the common ones, then those of the task's command, if it has one, then the solver's
    where a policy plans."""
    from segway_gym.envs.planar.task import SegwayTask

    kind = SegwayTask.from_kwargs(**results.get("env_kwargs", {})).commands.kind
    planned = any(SOLVER_METRICS[0] in metrics for metrics in results["policies"].values())
    return COLUMNS + TRACKING_COLUMNS.get(kind, []) + (SOLVER_COLUMNS if planned else [])


def cells(metrics: dict, table_columns=COLUMNS) -> list[str]:
    """One policy's row: each column's value formatted, ``–`` where it has none (or NaN)."""
    row = []
    for key, _, fmt in table_columns:
        value = metrics.get(key)
        row.append("–" if value is None or (isinstance(value, float) and math.isnan(value)) else fmt.format(value))
    return row


def title(results: dict) -> str:
    return f"{results['env_id']}: {results['episodes']} episodes, seed {results['seed']}"


def print_table(results: dict) -> None:
    """The evaluation's table on the terminal (rich)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title(results))
    table.add_column("policy", style="bold")
    shown = columns(results)
    for _, header, _ in shown:
        table.add_column(header, justify="right")
    for name, metrics in results["policies"].items():
        table.add_row(name, *cells(metrics, shown))
    Console(width=200).print(table)


def markdown(results: dict) -> str:
    """The evaluation as markdown: its table, then the cost per step term by term."""
    shown = columns(results)
    lines = [f"# {title(results)}", "",
             "| policy | " + " | ".join(header for _, header, _ in shown) + " |",
             "|---" * (len(shown) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(cells(m, shown)) + " |" for name, m in results["policies"].items()]
    lines += ["", "Cost per step, term by term (they add up to cost/step):", "",
              "| policy | " + " | ".join(term.removeprefix("cost_").replace("_", " ") for term in COST_TERMS) + " |",
              "|---" * (len(COST_TERMS) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(f"{m[term]:.5f}" if term in m else "–" for term in COST_TERMS) + " |"
              for name, m in results["policies"].items()]
    return "\n".join(lines) + "\n"


def write_results(results: dict, out: Path) -> list[str]:
    """``results.json``, ``results.csv`` and ``results.md`` in ``out``; returns their names."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.json", "w") as handle:
        json.dump(results, handle, indent=2, allow_nan=True)
    keys = [key for key, _, _ in columns(results)] + list(COST_TERMS)
    with open(out / "results.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["policy", *keys])
        for name, metrics in results["policies"].items():
            writer.writerow([name, *(metrics.get(key, "") for key in keys)])
    (out / "results.md").write_text(markdown(results))
    return ["results.json", "results.csv", "results.md"]


def write_suite(suite: dict, out: Path, plot: bool = True) -> list[str]:
    """``robust.json``, ``robust.csv``, ``robust.md`` (and ``robust.png``) in ``out``; returns their names."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "robust.json").write_text(json.dumps(suite, indent=2))
    (out / "robust.md").write_text(f"# Robustness suite: {suite['episodes']} episodes per condition, "
                                   f"seed {suite['seed']}\n\n{suite_table(suite)}\n")
    with open(out / "robust.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["condition", "policy", *SUITE_METRICS])
        for label, row in suite["results"].items():
            for name, m in row.items():
                writer.writerow([label, name, *(m[key] for key in SUITE_METRICS)])
    written = ["robust.json", "robust.csv", "robust.md"]
    if plot:
        from segway_gym.control.planar import plotting

        plotting.robust_suite(suite, out / "robust.png")
        written.append("robust.png")
    return written
