"""Statistics of a study's cells (episodes of one row and column) and their report text."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

Rows = list[dict[str, Any]]


def mean_std(values: Iterable[float]) -> tuple[float, float]:
    array = np.asarray([v for v in values if v is not None], dtype=float)
    if array.size == 0:
        return math.nan, math.nan
    return float(array.mean()), float(array.std(ddof=1)) if array.size > 1 else 0.0


def mean_of_present(stack: np.ndarray) -> np.ndarray:
    """The mean over the first axis of the values that are not NaN; NaN where none is
    (np.nanmean warns "Mean of empty slice" there: e.g. a time no episode reached)."""
    present = ~np.isnan(stack)
    counts = present.sum(axis=0)
    total = np.where(present, stack, 0.0).sum(axis=0)
    return np.where(counts > 0, total / np.maximum(counts, 1), np.nan)


def welch_p_value(first: Iterable[float], second: Iterable[float]) -> float:
    """Two-sided Welch t-test p-value."""
    from scipy import stats

    a, b = np.asarray(list(first), float), np.asarray(list(second), float)
    if a.size < 2 or b.size < 2:
        return math.nan
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def cell_summary(rows: Rows) -> dict[str, Any]:
    distance = mean_std(row["distance_m"] for row in rows)
    successes = sum(not row["fell"] for row in rows)
    summary = {
        "episodes": len(rows),
        "success_rate": successes / len(rows) if rows else math.nan,
        "distance_mean_m": distance[0],
        "distance_std_m": distance[1],
        "jerk_rms_mean": mean_std(row["desired_joint_jerk_rms"] for row in rows)[0],
    }
    if any(row.get("velocity_rmse_mps") is not None for row in rows):
        summary["velocity_rmse_mean_mps"] = mean_std(r.get("velocity_rmse_mps") for r in rows)[0]
    step_times = [r["mpc_step_ms_median"] for r in rows if r.get("mpc_step_ms_median") is not None]
    if step_times:
        summary["mpc_step_ms_median"] = float(np.median(step_times))
    return summary


def format_success(summary: dict[str, Any]) -> str:
    return f"{summary['success_rate'] * 100:.0f} %"


def format_mean_std(
    mean_and_std: tuple[float, float], episodes: int, spec: str, spread_spec: str = "", unit=""
) -> str:
    """ "mean ± std unit" over a cell's episodes; one episode has no spread to show."""
    mean, std = mean_and_std
    unit = f" {unit}" if unit else ""
    if episodes == 1:
        return f"{mean:{spec}}{unit} (one episode)"
    return f"{mean:{spec}} ± {std:{spread_spec or spec}}{unit}"


def format_distance(summary: dict[str, Any]) -> str:
    """Mean ± standard deviation of the distance over the cell's episodes."""
    spread = (summary["distance_mean_m"], summary["distance_std_m"])
    return format_mean_std(spread, summary.get("episodes", 2), ".2f", unit="m")


def format_cell(summary: dict[str, Any]) -> str:
    return f"{format_success(summary)}, {format_distance(summary)}"


def group_rows(rows: Rows) -> dict[tuple[str, str], Rows]:
    groups: dict[tuple[str, str], Rows] = {}
    for row in rows:
        groups.setdefault((row["row"], row["column"]), []).append(row)
    return groups


def one_scenario_cells(
    episodes: Rows, rows: Iterable[tuple[str, str]], scenario: str
) -> list[tuple[str, Rows]]:
    """(label, its episodes) of each (label, controller) row with episodes in the scenario."""
    groups = group_rows(episodes)
    return [(label, groups[(label, scenario)]) for label, _ in rows if (label, scenario) in groups]


def one_row_cells(episodes: Rows, label: str, columns: Iterable[str]) -> list[tuple[str, Rows]]:
    """(column, its episodes) of each of the row's columns that has episodes."""
    groups = group_rows(episodes)
    return [(column, groups[(label, column)]) for column in columns if (label, column) in groups]


def grid_cell(
    groups: dict[tuple[str, str], Rows], summary: dict[str, Any], label: str, column: str
) -> str:
    """A cell of a rows × columns table: its summary goes to `summary[label][column]`."""
    cell = groups.get((label, column))
    if not cell:
        return "–"
    summary.setdefault(label, {})[column] = cell_summary(cell)
    return format_cell(summary[label][column])


def grid_table(
    episodes: Rows, labels: Iterable[str], columns: Sequence[str], corner: str
) -> tuple[list[str], dict[str, Any]]:
    """A Markdown table of a row per label and a cell per column (`corner` heads the
    labels), and its summary: `summary[label][column]` of each cell with episodes."""
    groups = group_rows(episodes)
    lines = table_head(corner, *columns)
    summary: dict[str, Any] = {}
    for label in labels:
        lines.append(table_row(label, *(grid_cell(groups, summary, label, c) for c in columns)))
    return lines, summary


def table_row(*cells: str) -> str:
    """A Markdown table's row."""
    return "| " + " | ".join(cells) + " |"


def table_head(*columns: str) -> list[str]:
    """A Markdown table's header and rule."""
    return [table_row(*columns), "|" + "---|" * len(columns)]
