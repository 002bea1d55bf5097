"""Studies of single experts: the default expert's conditions, sampling, planners."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from drake_metaloco.studies.paper import (
    PAPER_EXPERT,
    PAPER_SAMPLING_ABLATION,
    PAPER_SAMPLING_ABLATION_P,
)
from drake_metaloco.studies.plots import bar_plot, grouped_bar_plot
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
    format_mean_std,
    format_success,
    group_rows,
    mean_std,
    one_row_cells,
    one_scenario_cells,
    table_head,
    welch_p_value,
)

EXPERT_CONDITIONS = ("default", "amputation", "damaged_motor", "push", "slippery", "lateral_force")


def conditions_tasks(
    label: str, controller: str, conditions: Sequence[str], episodes: int, seed: int
) -> list[EpisodeTask]:
    """One expert (row `label`) in each condition (scenario), over the study's seeds."""
    return [
        EpisodeTask(label, condition, controller, condition, s)
        for condition in conditions
        for s in seeds(seed, episodes)
    ]


def conditions_report(
    rows: list[dict[str, Any]],
    out: Path,
    *,
    label: str,
    conditions: Sequence[str],
    reference: dict[str, str],
    reference_column: str,
    title: str,
) -> tuple[list[str], dict[str, Any]]:
    """One expert's line per condition (its success and distance beside `reference`'s
    text), and its bar plot `distance_per_condition.png`: the report's lines and summary."""
    lines = table_head("condition", "ours: success, distance", reference_column)
    summary = {}
    for condition, cell in one_row_cells(rows, label, conditions):
        summary[condition] = cell_summary(cell)
        lines.append(
            f"| {condition} | {format_cell(summary[condition])} | {reference[condition]} |"
        )
    bar_plot(summary, out / "distance_per_condition.png", title)
    return lines, summary


def _expert_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return conditions_tasks("default expert", DEFAULT_EXPERT, EXPERT_CONDITIONS, episodes, seed)


def _expert_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    lines, summary = conditions_report(
        rows,
        out,
        label="default expert",
        conditions=EXPERT_CONDITIONS,
        reference=PAPER_EXPERT,
        reference_column="paper",
        title="default expert, 10 s episodes",
    )
    return "\n".join(lines), summary


#: The default expert with the planner it was trained with (CEM, 10 000 rows per step), as
#: its unconstrained twin plans: the ablation compares the sampling at equal budgets.
DEFAULT_EXPERT_TRAINED_PLANNER = (
    f"{DEFAULT_EXPERT}?planner=cem&population=250&iterations=4&horizon=10"
)
ABLATION_ROWS = (
    ("constrained", DEFAULT_EXPERT_TRAINED_PLANNER),
    ("unconstrained", "expert:default_unconstrained"),
)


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
            f"{format_mean_std(jerk, len(cell), '.3g', '.2g')} | {paper[label][1]} |"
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
    ("CEM 250 x 4 x H 10 (trained with)", DEFAULT_EXPERT_TRAINED_PLANNER),
    ("random shooting", "expert:default_random_shooting"),
    ("iCEM 100 x 1 x H 10 (shipped)", DEFAULT_EXPERT),
)


def _planner_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return one_scenario_tasks(PLANNER_EXPERTS, "default", episodes, seed)


def _planner_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    lines = table_head("planner", "model rows per step", "success, distance", "MPC step median")
    summary = {}
    for label, cell in one_scenario_cells(rows, PLANNER_EXPERTS, "default"):
        summary[label] = cell_summary(cell)
        step = summary[label].get("mpc_step_ms_median", math.nan)
        evaluations = int(cell[0].get("mpc_model_evaluations_per_step") or 0)
        lines.append(f"| {label} | {evaluations} | {format_cell(summary[label])} | {step:.1f} ms |")
    return _with_bar_plot(
        lines,
        summary,
        out / "distance_per_planner.png",
        "planners at equal model budget",
        PLANNER_EXPERTS,
    )


#: iCEM at about equal time per step (one iteration; populations chosen so that the MPC
#: step takes about 5 ms on one idle thread, measured with `expert:default?planner=icem&...`).
HORIZON_SWEEP = ((10, 180), (15, 100), (20, 60), (25, 40))
HORIZON_SWEEP_SCENARIOS = ("default", "push")


def horizon_sweep_rows() -> tuple[tuple[str, str], ...]:
    return tuple(
        (
            f"iCEM {population} x 1 x H {horizon}",
            f"{DEFAULT_EXPERT}?planner=icem&population={population}&iterations=1&horizon={horizon}",
        )
        for horizon, population in HORIZON_SWEEP
    )


def _horizon_sweep_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        task
        for scenario in HORIZON_SWEEP_SCENARIOS
        for task in one_scenario_tasks(horizon_sweep_rows(), scenario, episodes, seed)
    ]


def _horizon_sweep_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    lines = table_head(
        "planner (population x iterations x horizon)",
        "rows per step",
        "MPC step median",
        *(f"{scenario}: success, distance" for scenario in HORIZON_SWEEP_SCENARIOS),
    )
    summary: dict[str, Any] = {}
    groups = group_rows(rows)
    for label, _ in horizon_sweep_rows():
        cells = {s: groups.get((label, s), []) for s in HORIZON_SWEEP_SCENARIOS}
        everything = [row for cell in cells.values() for row in cell]
        if not everything:
            continue
        summary[label] = {s: cell_summary(cell) for s, cell in cells.items() if cell}
        step = cell_summary(everything).get("mpc_step_ms_median", math.nan)
        evaluations = int(everything[0].get("mpc_model_evaluations_per_step") or 0)
        summary[label] |= {"mpc_step_ms_median": step, "model_rows_per_step": evaluations}
        texts = [
            format_cell(summary[label][s]) if s in summary[label] else "–"
            for s in HORIZON_SWEEP_SCENARIOS
        ]
        lines.append(f"| {label} | {evaluations} | {step:.1f} ms | " + " | ".join(texts) + " |")
    grouped_bar_plot(
        summary,
        [label for label, _ in horizon_sweep_rows()],
        HORIZON_SWEEP_SCENARIOS,
        out / "distance_per_horizon.png",
        "iCEM at about equal time per step: horizon vs population",
    )
    return "\n".join(lines), summary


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
        "horizon_sweep",
        "the default expert's model with iCEM at horizons 10, 15, 20 and 25 and about "
        "equal time per step, walking and pushed",
        10,
        _horizon_sweep_tasks,
        _horizon_sweep_report,
    ),
    Study(
        "planners",
        "CEM vs random shooting experts at equal model evaluations per step (10 000 rows), "
        "and the iCEM the default expert now plans with",
        10,
        _planner_tasks,
        _planner_report,
    ),
)
