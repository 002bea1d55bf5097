"""Studies of the friction meta-model: friction decreasing over an episode, fixed frictions."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.studies import stats
from drake_metaloco.studies.paper import PAPER_DECREASING_FRICTION, PAPER_FRICTION_SWEEP
from drake_metaloco.studies.plots import likelihood_plot, pyplot
from drake_metaloco.studies.registry import Study, register, seeds
from drake_metaloco.studies.runner import EpisodeTask

META_FRICTION = "meta:frictions"
FRICTION_ROWS = (
    ("meta-trained (0.2, 0.4, 0.6)", META_FRICTION),
    ("expert μ 0.2", "expert:slippery"),
    ("expert μ 0.4", "expert:friction_0.4"),
    ("expert μ 0.6", "expert:friction_0.6"),
)


def _decreasing_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(
            label, "decreasing_friction", controller, "decreasing_friction", s, keep_series=True
        )
        for label, controller in FRICTION_ROWS
        for s in seeds(seed, episodes)
    ]


def _decreasing_report(rows: stats.Rows, out: Path) -> tuple[str, dict[str, Any]]:
    groups = stats.group_rows(rows)
    meta_label = FRICTION_ROWS[0][0]
    lines = stats.table_head("model", "success", "distance", "Welch p vs meta")
    summary: dict[str, Any] = {}
    meta_rows = groups.get((meta_label, "decreasing_friction"), [])
    for label, cell in stats.one_scenario_cells(rows, FRICTION_ROWS, "decreasing_friction"):
        summary[label] = stats.cell_summary(cell)
        p = (
            stats.welch_p_value(
                [r["distance_m"] for r in meta_rows], [r["distance_m"] for r in cell]
            )
            if label != meta_label
            else math.nan
        )
        summary[label]["p_value_vs_meta"] = p
        s = summary[label]
        lines.append(
            f"| {label} | {stats.format_success(s)} | {stats.format_distance(s)} | "
            f"{'' if label == meta_label else f'{p:.2g}'} |"
        )
    lines.append(f"\n{PAPER_DECREASING_FRICTION}")
    shares = likelihood_plot(
        rows,
        meta_label,
        out / "decreasing_friction_likelihoods.png",
        "decreasing friction 0.8 → 0.1 over 10 s",
    )
    if shares:
        summary["most_likely_condition_by_second"] = shares
        lines.append(
            "\nMost likely condition (meta-trained, majority over episodes) per second: "
            + ", ".join(f"{t}–{t + 1} s: {name}" for t, name in shares.items())
        )
    return "\n".join(lines), summary


SWEEP_FRICTIONS = tuple(round(0.1 + 0.05 * i, 2) for i in range(15))


def _sweep_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(
            label,
            f"{mu:.2f}",
            controller,
            "default",
            s,
            scenario_text=f"friction: {{times_s: [0.0], values: [{mu}]}}",
        )
        for label, controller in FRICTION_ROWS
        for mu in SWEEP_FRICTIONS
        for s in seeds(seed, episodes)
    ]


def _sweep_report(rows: stats.Rows, out: Path) -> tuple[str, dict[str, Any]]:
    groups = stats.group_rows(rows)
    labels = [label for label, _ in FRICTION_ROWS]
    lines = stats.table_head("μ", *labels)
    summary: dict[str, Any] = {}
    for mu in SWEEP_FRICTIONS:
        cells = [stats.grid_cell(groups, summary, label, f"{mu:.2f}") for label in labels]
        lines.append(stats.table_row(f"{mu:.2f}", *cells))
    for label in labels:
        distances = [c["distance_mean_m"] for c in summary.get(label, {}).values()]
        if distances:
            summary[label]["mean_over_sweep_m"] = float(np.mean(distances))
    lines.append(
        "\nMean distance over the sweep: "
        + ", ".join(
            f"{label} {summary[label]['mean_over_sweep_m']:.2f} m"
            for label in labels
            if label in summary
        )
        + f". {PAPER_FRICTION_SWEEP}"
    )
    _sweep_plot(summary, labels, out / "friction_sweep.png")
    return "\n".join(lines), summary


def _sweep_plot(summary: dict[str, Any], labels: list[str], path: Path) -> None:
    """Mean distance (± one standard deviation) against the friction, one line per model."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(7, 4))
    for label in labels:
        cells = summary.get(label, {})
        mus = [mu for mu in SWEEP_FRICTIONS if f"{mu:.2f}" in cells]
        means = np.array([cells[f"{mu:.2f}"]["distance_mean_m"] for mu in mus])
        stds = np.array([cells[f"{mu:.2f}"]["distance_std_m"] for mu in mus])
        axis.plot(mus, means, marker="o", label=label)
        axis.fill_between(mus, means - stds, means + stds, alpha=0.15)
    axis.set_xlabel("ground friction μ")
    axis.set_ylabel("distance in 10 s (m)")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


register(
    Study(
        "decreasing_friction",
        "friction 0.8 → 0.1 over 10 s: the friction meta-model vs the three friction experts",
        20,
        _decreasing_tasks,
        _decreasing_report,
    ),
    Study(
        "friction_sweep",
        "fixed friction 0.1 to 0.8 in 0.05 steps: the friction meta-model vs the three experts",
        3,
        _sweep_tasks,
        _sweep_report,
    ),
)
