"""Studies of the four-condition meta-model: Table I and the 20 s sequence."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.studies.paper import PAPER_SEQUENCE, PAPER_TABLE1
from drake_metaloco.studies.plots import grouped_bar_plot, likelihood_plot
from drake_metaloco.studies.registry import (
    DEFAULT_EXPERT,
    META_FOUR,
    META_FOUR_MIRRORED,
    Study,
    register,
    seeds,
)
from drake_metaloco.studies.runner import EpisodeTask
from drake_metaloco.studies.stats import (
    Rows,
    cell_summary,
    format_distance,
    format_success,
    grid_cell,
    group_rows,
    one_scenario_cells,
    table_head,
    table_row,
    welch_p_value,
)

TABLE1_CONDITIONS = ("default", "slippery", "lateral_force", "damaged_motor")
# Attribution the paper lacks: how much of the meta row is online adaptation, how much data.
META_FOUR_NO_ADAPTATION = f"{META_FOUR}?inner_steps=0&choose_condition=false"
POOLED_FOUR = "expert:pooled_four"
ATTRIBUTION_ROWS = (
    ("meta-trained, adaptation off", META_FOUR_NO_ADAPTATION),
    ("pooled expert (all four conditions' data, no latents)", POOLED_FOUR),
)
MIRRORED_ROWS = (("meta-trained with mirrored data", META_FOUR_MIRRORED),)
TABLE1_ROWS = (
    ("default expert", "expert:default"),
    ("slippery expert", "expert:slippery"),
    ("lateral_force expert", "expert:lateral_force"),
    ("damaged_motor expert", "expert:damaged_motor"),
    ("meta-trained", META_FOUR),
    *MIRRORED_ROWS,
    *ATTRIBUTION_ROWS,
)


def _table1_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(
            label, condition, controller, condition, s, keep_series=controller.startswith("meta:")
        )
        for label, controller in TABLE1_ROWS
        for condition in TABLE1_CONDITIONS
        for s in seeds(seed, episodes)
    ]


def _table1_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    lines = table_head("model \\ condition", *TABLE1_CONDITIONS, "mean distance")
    summary: dict[str, Any] = {}
    for label, _ in TABLE1_ROWS:
        cells = [grid_cell(groups, summary, label, condition) for condition in TABLE1_CONDITIONS]
        distances = [c["distance_mean_m"] for c in summary.get(label, {}).values()]
        mean = float(np.mean(distances)) if len(distances) == len(TABLE1_CONDITIONS) else math.nan
        summary.setdefault(label, {})["mean_distance_m"] = mean
        lines.append(table_row(label, *cells, f"{mean:.2f} m"))
        paper = PAPER_TABLE1.get(label, ("—",) * len(TABLE1_CONDITIONS))  # not in the paper
        lines.append("| *paper* | " + " | ".join(f"*{v}*" for v in paper) + " | |")
    grouped_bar_plot(
        summary,
        [label for label, _ in TABLE1_ROWS],
        TABLE1_CONDITIONS,
        out / "table1_distance.png",
        figsize=(9, 4),
    )
    return "\n".join(lines), summary


SEQUENCE_ROWS = (("meta-trained", META_FOUR), ("default expert", DEFAULT_EXPERT), *ATTRIBUTION_ROWS)


def sequence_tasks(
    study_rows: Sequence[tuple[str, str]], scenario: str, episodes: int, seed: int
) -> list[EpisodeTask]:
    """Each (label, controller) row in a sequence scenario, keeping the time series (the
    condition likelihoods' plot)."""
    return [
        EpisodeTask(label, scenario, controller, scenario, s, keep_series=True)
        for label, controller in study_rows
        for s in seeds(seed, episodes)
    ]


def sequence_report(
    rows: Rows,
    out: Path,
    *,
    study_rows: Sequence[tuple[str, str]],
    scenario: str,
    compared: tuple[str, str],
    paper: dict[str, str] | None,
    likelihoods_title: str,
    likelihoods_file: str,
) -> tuple[list[str], dict[str, Any]]:
    """A line per row (success, distance in 20 s, the paper's figure unless `paper` is
    None), Welch's p-value on the distance of the `compared` rows (meta-trained, its
    baseline) and the likelihood plot of the first: the report's lines and summary."""
    lines = table_head("model", "success", "distance in 20 s", *(("paper",) if paper else ()))
    summary: dict[str, Any] = {}
    for label, cell in one_scenario_cells(rows, study_rows, scenario):
        summary[label] = cell_summary(cell)
        s = summary[label]
        figures = (paper.get(label, "—"),) if paper else ()  # rows not in the paper: a dash
        lines.append(table_row(label, format_success(s), format_distance(s), *figures))
    meta, baseline = compared
    if meta in summary and baseline in summary:
        groups = group_rows(rows)
        p = welch_p_value(
            *([r["distance_m"] for r in groups[(label, scenario)]] for label in compared)
        )
        summary["p_value_distance"] = p
        lines.append(f"\nWelch t-test on distance, {meta} vs {baseline}: p = {p:.2g}.")
    likelihood_plot(rows, meta, out / likelihoods_file, likelihoods_title)
    return lines, summary


def _sequence_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return sequence_tasks(SEQUENCE_ROWS, "sequence", episodes, seed)


def _sequence_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    lines, summary = sequence_report(
        rows,
        out,
        study_rows=SEQUENCE_ROWS,
        scenario="sequence",
        compared=("meta-trained", "default expert"),
        paper=PAPER_SEQUENCE,
        likelihoods_title="sequence: default → blocked hip (5 s) → slippery (10 s) → "
        "lateral force (15 s)",
        likelihoods_file="sequence_condition_likelihoods.png",
    )
    return "\n".join(lines), summary


register(
    Study(
        "table1",
        "Table I: four experts and the meta-trained model in four conditions",
        10,
        _table1_tasks,
        _table1_report,
    ),
    Study(
        "sequence",
        "the 20 s sequence: meta-trained vs the default expert",
        20,
        _sequence_tasks,
        _sequence_report,
    ),
)
