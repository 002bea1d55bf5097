"""Studies of single experts: the default expert's conditions, sampling, planners."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from drake_metaloco.studies.paper import (
    PAPER_EXPERT,
    PAPER_SAMPLING_ABLATION,
    PAPER_SAMPLING_ABLATION_P,
)
from drake_metaloco.studies.plots import bar_plot
from drake_metaloco.studies.registry import (
    DEFAULT_EXPERT,
    Study,
    one_scenario_tasks,
    register,
    seeds,
)
from drake_metaloco.studies.runner import EpisodeTask
from drake_metaloco.studies.stats import (
    cell_summary,
    format_cell,
    format_distance,
    format_success,
    group_rows,
    mean_std,
    one_row_cells,
    one_scenario_cells,
    table_head,
    welch_p_value,
)

EXPERT_CONDITIONS = ("default", "amputation", "damaged_motor", "push", "slippery", "lateral_force")


def _expert_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask("default expert", condition, DEFAULT_EXPERT, condition, s)
        for condition in EXPERT_CONDITIONS
        for s in seeds(seed, episodes)
    ]


def _expert_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    lines = table_head("condition", "ours: success, distance", "paper")
    summary = {}
    for condition, cell in one_row_cells(rows, "default expert", EXPERT_CONDITIONS):
        summary[condition] = cell_summary(cell)
        lines.append(
            f"| {condition} | {format_cell(summary[condition])} | {PAPER_EXPERT[condition]} |"
        )
    bar_plot(summary, out / "distance_per_condition.png", "default expert, 10 s episodes")
    return "\n".join(lines), summary


ABLATION_ROWS = (("constrained", DEFAULT_EXPERT), ("unconstrained", "expert:default_unconstrained"))


def _ablation_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return one_scenario_tasks(ABLATION_ROWS, "default", episodes, seed)


def _ablation_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    paper = PAPER_SAMPLING_ABLATION
    lines = table_head(
        "sampling",
        "success",
        "distance",
        "paper distance",
        "desired-joint jerk RMS (rad/s³)",
        "paper jerk",
    )
    summary = {}
    for label, cell in one_scenario_cells(rows, ABLATION_ROWS, "default"):
        jerk = mean_std(r["desired_joint_jerk_rms"] for r in cell)
        summary[label] = cell_summary(cell) | {"jerk_rms_std": jerk[1]}
        s = summary[label]
        lines.append(
            f"| {label} | {format_success(s)} | {format_distance(s)} | {paper[label][0]} | "
            f"{jerk[0]:.3g} ± {jerk[1]:.2g} | {paper[label][1]} |"
        )
    if len(summary) == 2:
        groups = group_rows(rows)
        a, b = (groups[(label, "default")] for label, _ in ABLATION_ROWS)
        p_distance = welch_p_value([r["distance_m"] for r in a], [r["distance_m"] for r in b])
        p_jerk = welch_p_value(
            [r["desired_joint_jerk_rms"] for r in a], [r["desired_joint_jerk_rms"] for r in b]
        )
        summary["p_value_distance"], summary["p_value_jerk"] = p_distance, p_jerk
        lines.append(
            f"\nWelch t-test: distance p = {p_distance:.2g}, jerk p = {p_jerk:.2g} "
            f"{PAPER_SAMPLING_ABLATION_P}."
        )
    return _with_bar_plot(
        lines,
        summary,
        out / "distance_constrained_vs_unconstrained.png",
        "sampling ablation",
        ABLATION_ROWS,
    )


def _with_bar_plot(lines, summary, path: Path, title: str, rows) -> tuple[str, dict[str, Any]]:
    """The report's text and summary, after drawing its rows' distances as bars."""
    bar_plot(summary, path, title, keys=[label for label, _ in rows])
    return "\n".join(lines), summary


PLANNER_EXPERTS = (
    ("CEM (shipped)", DEFAULT_EXPERT),
    ("random shooting", "expert:default_random_shooting"),
)


def _planner_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return one_scenario_tasks(PLANNER_EXPERTS, "default", episodes, seed)


def _planner_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    lines = table_head(
        "planner (10 000 model rows per step)", "success, distance", "MPC step median"
    )
    summary = {}
    for label, cell in one_scenario_cells(rows, PLANNER_EXPERTS, "default"):
        summary[label] = cell_summary(cell)
        step = summary[label].get("mpc_step_ms_median", math.nan)
        lines.append(f"| {label} | {format_cell(summary[label])} | {step:.1f} ms |")
    return _with_bar_plot(
        lines,
        summary,
        out / "distance_per_planner.png",
        "planners at equal model budget",
        PLANNER_EXPERTS,
    )


register(
    Study(
        "expert",
        "the default expert in default, amputation, damaged_motor, push, "
        "slippery and lateral_force",
        10,
        _expert_tasks,
        _expert_report,
    ),
    Study(
        "sampling_ablation",
        "constrained vs unconstrained action sampling (experts "
        "trained each way, same model budget)",
        20,
        _ablation_tasks,
        _ablation_report,
    ),
    Study(
        "planners",
        "CEM vs random shooting experts at equal model evaluations per step",
        10,
        _planner_tasks,
        _planner_report,
    ),
)
