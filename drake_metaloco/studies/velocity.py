"""The velocity-tracking study: the 0.5 m/s expert following varying commands."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.studies.paper import PAPER_VELOCITY
from drake_metaloco.studies.plots import pyplot, smooth
from drake_metaloco.studies.registry import DEFAULT_EXPERT, Study, register, seeds
from drake_metaloco.studies.runner import EpisodeTask, series_of
from drake_metaloco.studies.stats import (
    Rows,
    cell_summary,
    format_distance,
    format_mean_std,
    format_success,
    mean_std,
    one_row_cells,
    table_head,
)

VELOCITY_SCENARIOS = ("varying_velocity", "random_velocity")


def _velocity_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask("default expert", scenario, DEFAULT_EXPERT, scenario, s, keep_series=True)
        for scenario in VELOCITY_SCENARIOS
        for s in seeds(seed, episodes)
    ]


def _velocity_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    lines = table_head(
        "command", "success", "forward-velocity RMSE to the command (m/s)", "distance"
    )
    summary = {}
    for scenario, cell in one_row_cells(rows, "default expert", VELOCITY_SCENARIOS):
        rmse = mean_std(r.get("velocity_rmse_mps") for r in cell)
        summary[scenario] = cell_summary(cell) | {"velocity_rmse_std_mps": rmse[1]}
        s = summary[scenario]
        lines.append(
            f"| {scenario} | {format_success(s)} | {format_mean_std(rmse, len(cell), '.3f')} | "
            f"{format_distance(s)} |"
        )
    lines.append(f"\n{PAPER_VELOCITY}; the model was trained at 0.5 m/s only, as the paper's.")
    _velocity_plot(rows, out)
    return "\n".join(lines), summary


def _velocity_plot(rows: Rows, out: Path) -> None:
    """The command and the measured velocity of the first three seeds, per scenario."""
    plt = pyplot()
    figure, axes = plt.subplots(len(VELOCITY_SCENARIOS), 1, figsize=(8, 6), sharex=True)
    for axis, scenario in zip(np.atleast_1d(axes), VELOCITY_SCENARIOS, strict=True):
        cell = sorted((r for r in rows if r["column"] == scenario), key=lambda r: r["seed"])
        for index, row in enumerate(cell[:3]):
            series = series_of(row, out)
            if series is None:
                continue
            color = f"C{index}"
            axis.plot(
                series["times_s"],
                series["commanded_velocity"],
                "--",
                color=color,
                linewidth=1,
                label=f"command (seed {row['seed']})",
            )
            axis.plot(
                series["times_s"],
                smooth(series["forward_velocity"]),
                color=color,
                alpha=0.8,
                label=f"measured (seed {row['seed']}, 0.2 s mean)",
            )
        axis.set_title(scenario)
        axis.set_ylabel("forward velocity (m/s)")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    figure.tight_layout()
    figure.savefig(out / "velocity_tracking.png", dpi=110)
    plt.close(figure)


register(
    Study(
        "velocity_tracking",
        "the 0.5 m/s expert following varying and random commands",
        10,
        _velocity_tasks,
        _velocity_report,
    )
)
