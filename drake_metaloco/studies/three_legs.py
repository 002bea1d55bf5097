"""Studies on three legs: a lower leg missing from the start or lost mid-walk, and the
lateral force on both sides with mirrored data."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.blocks.controllers import ANY_LEG
from drake_metaloco.blocks.controllers.any_leg import (
    ANY_LEG_AUTHORS_LIMITS,
    ANY_LEG_FASTER_RECOVERY,
)
from drake_metaloco.robots import robot_description
from drake_metaloco.studies.paper import PAPER_ANY_LEG, PAPER_LEG_LOSS, PAPER_THREE_LEGS
from drake_metaloco.studies.plots import (
    bar_plot,
    condition_names_of,
    grouped_bar_plot,
    pyplot,
    smooth,
)
from drake_metaloco.studies.registry import (
    DEFAULT_EXPERT,
    META_FOUR,
    META_FOUR_MIRRORED,
    Study,
    one_scenario_tasks,
    register,
    seeds,
)
from drake_metaloco.studies.runner import EpisodeTask, series_of
from drake_metaloco.studies.stats import (
    Rows,
    cell_summary,
    format_cell,
    format_distance,
    format_mean_std,
    format_success,
    grid_cell,
    grid_table,
    group_rows,
    mean_of_present,
    mean_std,
    one_scenario_cells,
    table_head,
    table_row,
)

AMPUTATION_EXPERT = "expert:amputation"
META_THREE_LEGS = "meta:three_legs"
AMPUTATION_ROWS = (
    ("default expert", DEFAULT_EXPERT),
    ("from scratch, four-legged box", "expert:amputation_from_scratch"),
    ("default model in the stance box, untrained", "expert:amputation_stance_untrained"),
    ("fine-tuned from default, four-legged box", "expert:amputation_finetuned_no_stance"),
    ("stance, from scratch", "expert:amputation_stance_scratch"),
    ("stance + fine-tuned from default (amputation expert)", AMPUTATION_EXPERT),
    ("meta-trained, three legs", META_THREE_LEGS),
)
#: The SpotMicro's legs from the paper's missing one, the front right, round the body
#: counter-clockwise seen from above: the columns of the any-leg tables.
LEGS = robot_description().legs_counterclockwise_from("front_right")
#: The loss detector feeding the experts told of each leg's loss (mirrored for the other two).
ANY_LEG_CONTROLLER = ANY_LEG
ANY_LEG_LABEL = "loss detector + told experts"
#: Its planner at half the population and one iteration: faster than real time on one
#: thread, idle and beside a busy process (`benchmarks/controller_speed.py`).
ANY_LEG_REAL_TIME = "?population=100&iterations=1"
ANY_LEG_ROWS = (
    ("stand", "stand"),
    ("default expert", DEFAULT_EXPERT),
    ("meta-trained, three legs", META_THREE_LEGS),
    (ANY_LEG_LABEL, ANY_LEG_CONTROLLER),
    # The ablation of its held first step (`LegLossController`'s `hold_first_step`).
    (f"{ANY_LEG_LABEL}, first step planned blind", f"{ANY_LEG_CONTROLLER}?hold_first_step=false"),
)


def _time_up(cell: Rows) -> tuple[float, float]:
    """Mean and standard deviation of the time before the fall: an episode ends at it."""
    return mean_std(row["duration_s"] for row in cell)


def _amputation_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return one_scenario_tasks(AMPUTATION_ROWS, "amputation", episodes, seed)


def _amputation_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    lines = table_head("controller", "success, distance", "time before the fall (s)", "paper")
    summary = {}
    for label, cell in one_scenario_cells(rows, AMPUTATION_ROWS, "amputation"):
        up = _time_up(cell)
        summary[label] = cell_summary(cell) | {"time_up_mean_s": up[0], "time_up_std_s": up[1]}
        paper = PAPER_THREE_LEGS if label.endswith("(amputation expert)") else "—"
        lines.append(
            f"| {label} | {format_cell(summary[label])} | {format_mean_std(up, len(cell), '.1f')} "
            f"| {paper} |"
        )
    bar_plot(summary, out / "distance_on_three_legs.png", "front-right lower leg missing, 10 s")
    return "\n".join(lines), summary


def _leg_text(leg: str, start_s: float = 0.0) -> str:
    return f"{{amputations: [{{leg: {leg}, start_s: {start_s}}}]}}"


def _any_leg_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(label, leg, controller, "amputation", s, scenario_text=_leg_text(leg))
        for label, controller in ANY_LEG_ROWS
        for leg in LEGS
        for s in seeds(seed, episodes)
    ]


def _any_leg_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    lines = table_head("controller \\ lower leg missing", *LEGS)
    summary: dict[str, Any] = {}
    for label, _ in ANY_LEG_ROWS:
        cells = []
        for leg in LEGS:
            text = grid_cell(groups, summary, label, leg)
            if (label, leg) in groups:
                up = _time_up(groups[(label, leg)])
                summary[label][leg]["time_up_mean_s"] = up[0]
                text += f" (up {up[0]:.1f} s)"
            cells.append(text)
        lines.append(table_row(label, *cells))
    lines.append(f"\n{PAPER_ANY_LEG}")
    grouped_bar_plot(
        summary,
        [label for label, _ in ANY_LEG_ROWS],
        LEGS,
        out / "distance_per_missing_leg.png",
        "one lower leg missing from the start",
    )
    return "\n".join(lines), summary


def leg_loss_time_s(seed: int) -> float:
    """When the leg is lost in a `leg_loss` episode: 2.0 to 6.0 s in 0.1 s steps, by seed."""
    return 2.0 + (seed * 37 % 41) / 10.0


def late_leg_loss_time_s(seed: int) -> float:
    """When the leg is lost in a `leg_loss_late` episode: 1.0 to 8.0 s in 0.1 s steps."""
    return 1.0 + (seed * 37 % 71) / 10.0


LossTime = Callable[[int], float]
LEG_LOSS_LABEL = "meta-trained, three legs"


def leg_loss_tasks(
    rows: Sequence[tuple[str, str, Sequence[str]]],
    episodes: int,
    seed: int,
    loss_time: LossTime,
    *,
    no_damage: bool = True,
) -> list[EpisodeTask]:
    """Each (label, controller, legs) row walking on four legs, then losing each of its legs
    at `loss_time(seed)`; with `no_damage`, its walk without a loss too."""
    tasks = []
    for label, controller, legs in rows:
        columns = [("no damage", "")] if no_damage else []
        columns += [(leg, "") for leg in legs]
        for column, _ in columns:
            for s in seeds(seed, episodes):
                text = "" if column == "no damage" else _leg_text(column, loss_time(s))
                tasks.append(
                    EpisodeTask(label, column, controller, "default", s, text, keep_series=True)
                )
    return tasks


def leg_loss_report(
    rows: Rows, out: Path, labels: Sequence[str], loss_time: LossTime, times_text: str
) -> tuple[str, dict[str, Any]]:
    """Per row and leg: survival, distance in all and before and after the loss, the
    condition recognised (meta controllers), and the likelihood plot of the first row."""
    groups = group_rows(rows)
    lines = table_head(
        "controller",
        "lower leg lost",
        "success",
        "distance in 10 s",
        "before the loss",
        "after the loss",
        "recognised as: most likely condition 0.5–1.5 s after the loss, or the leg the "
        "detector found (and when)",
    )
    summary: dict[str, Any] = {}
    for label in labels:
        names = condition_names_of(rows, label)
        columns = sorted(
            {column for row, column in groups if row == label},
            key=lambda c: (c != "no damage", LEGS.index(c) if c in LEGS else 0),
        )
        for column in columns:
            cell = groups[(label, column)]
            entry = summary.setdefault(label, {})[column] = cell_summary(cell)
            if column == "no damage":
                lines.append(f"| {label} | none (four legs) | {format_cell(entry)} | | | | |")
                continue
            before, after, chosen = _around_the_loss(cell, out, names, loss_time)
            entry |= {
                "distance_before_loss_mean_m": mean_std(before)[0],
                "distance_after_loss_mean_m": mean_std(after)[0],
                "detected_as": {name: chosen.count(name) for name in sorted(set(chosen))},
            }
            detected = ", ".join(f"{name} ×{count}" for name, count in entry["detected_as"].items())
            found = _found_by_detector(cell, loss_time)
            if found:
                entry |= found
                delay = found["detection_delay_mean_s"]
                detected = ", ".join(
                    f"{name} ×{count}" for name, count in found["found_lost"].items()
                ) + ("" if delay is None else f" ({delay:.2f} s after the loss)")
            lines.append(
                f"| {label} | {column} | {format_success(entry)} | {format_distance(entry)} | "
                f"{mean_std(before)[0]:.2f} m | {mean_std(after)[0]:.2f} m | {detected} |"
            )
    lines.append(
        f"\nThe leg is lost at {times_text} (by seed); an episode that falls counts its "
        f"distance up to the fall. {PAPER_LEG_LOSS}"
    )
    if labels:
        _leg_loss_plot(rows, out, condition_names_of(rows, labels[0]), labels[0], loss_time)
    return "\n".join(lines), summary


LEG_LOSS_ROWS = (
    (LEG_LOSS_LABEL, META_THREE_LEGS, LEGS),
    (ANY_LEG_LABEL, ANY_LEG_CONTROLLER, LEGS),
)
#: `any_leg`'s choice of the faster move after a loss (front legs, `ANY_LEG_MPC_OPTIONS`)
#: against the authors' limits and against the faster move for all four legs: the
#: ablation rows of leg_loss_late. At the authors' limits only the front legs are run: the
#: rear legs' told experts are the default's.
ANY_LEG_AFTER_LOSS_ROWS = (
    (
        f"{ANY_LEG_LABEL}, the authors' limits after the loss",
        f"{ANY_LEG_CONTROLLER}?{ANY_LEG_AUTHORS_LIMITS}",
        ("front_right", "front_left"),
    ),
    (
        f"{ANY_LEG_LABEL}, accelerating twice as fast after the loss",
        f"{ANY_LEG_CONTROLLER}?{ANY_LEG_FASTER_RECOVERY}",
        LEGS,
    ),
)
#: The any-leg controller's choices, each against the other option: the loss found a
#: step later (the knee's position confirming it; on the front legs, where it mattered on
#: the tuning seeds), the rear-left told expert's four-legged gait before the loss, and a
#: planner that runs in real time.
ANY_LEG_ABLATION_ROWS = (
    (
        f"{ANY_LEG_LABEL}, found a step later",
        f"{ANY_LEG_CONTROLLER}?confirm_with_position=true",
        ("front_right", "front_left"),
    ),
    (
        f"{ANY_LEG_LABEL}, rear-left gait before the loss",
        f"{ANY_LEG_CONTROLLER}?four_legged=rear_left",
        LEGS,
    ),
    (
        f"{ANY_LEG_LABEL}, iCEM 100 × 1 × H 15 (faster than real time)",
        f"{ANY_LEG_CONTROLLER}{ANY_LEG_REAL_TIME}",
        LEGS,
    ),
)


def leg_loss_study(
    name: str,
    description: str,
    rows: Sequence[tuple[str, str, Sequence[str]]],
    loss_time: LossTime,
    times_text: str,
    *,
    no_damage: bool = True,
) -> Study:
    """A study of `rows` losing their legs at `loss_time(seed)` (said as `times_text`)."""
    return Study(
        name,
        description,
        10,
        functools.partial(leg_loss_tasks, rows, loss_time=loss_time, no_damage=no_damage),
        functools.partial(
            leg_loss_report,
            labels=[label for label, _, _ in rows],
            loss_time=loss_time,
            times_text=times_text,
        ),
    )


def _found_by_detector(cell: Rows, loss_time: LossTime) -> dict[str, Any]:
    """Which leg a loss detector found in the cell's episodes and how long after the loss
    (mean), or {} for a controller without one."""
    if not any("lost_leg_detected" in row for row in cell):
        return {}
    names = [str(row.get("lost_leg_detected") or "none") for row in cell]
    delays = [
        float(row["lost_leg_detected_at_s"]) - loss_time(int(row["seed"]))
        for row in cell
        if row.get("lost_leg_detected_at_s") not in (None, "")
    ]
    return {
        "found_lost": {name: names.count(name) for name in sorted(set(names))},
        "detection_delay_mean_s": float(np.mean(delays)) if delays else None,
    }


def _around_the_loss(
    cell: Rows, out: Path, names: list[str], loss_time: LossTime
) -> tuple[list[float], list[float], list[str]]:
    """Per episode of the cell: the distance before and after the loss, and the condition
    most likely 0.5–1.5 s after it."""
    before, after, chosen = [], [], []
    for row in cell:
        data = series_of(row, out)
        if data is None:
            continue
        loss = loss_time(int(row["seed"]))
        times, x = data["times_s"], data["base_positions"][:, 0]
        at_loss = int(np.searchsorted(times, loss))
        if at_loss < len(times):
            before.append(float(x[at_loss] - x[0]))
            after.append(float(x[-1] - x[at_loss]))
        if "condition_likelihoods" in data and names:
            window = (data["condition_times_s"] >= loss + 0.5) & (
                data["condition_times_s"] < loss + 1.5
            )
            if window.any():
                mean = data["condition_likelihoods"][window].mean(axis=0)
                chosen.append(names[int(np.argmax(mean))])
    return before, after, chosen


def _leg_loss_plot(
    rows: Rows, out: Path, names: list[str], label: str, loss_time: LossTime
) -> None:
    """Mean condition likelihoods against the time since the loss, one panel per leg."""
    from drake_metaloco.blocks.controllers.base import CONTROL_PERIOD_S

    plt = pyplot()
    figure, axes = plt.subplots(1, len(LEGS), figsize=(14, 3.2), sharey=True)
    drawn = False
    for axis, leg in zip(axes, LEGS, strict=True):
        curves = []
        for row in rows:
            if row["column"] != leg or row["row"] != label:
                continue
            data = series_of(row, out)
            if data is None or "condition_likelihoods" not in data:
                continue
            relative = data["condition_times_s"] - loss_time(int(row["seed"]))
            grid = np.arange(-1.0, 3.0, CONTROL_PERIOD_S)
            likelihoods = data["condition_likelihoods"]
            curve = np.full((len(grid), likelihoods.shape[1]), np.nan)
            inside = (grid >= relative[0]) & (grid <= relative[-1])
            for index in range(likelihoods.shape[1]):
                curve[inside, index] = np.interp(grid[inside], relative, likelihoods[:, index])
            curves.append(curve)
        if not curves:
            continue
        drawn = True
        mean = mean_of_present(np.array(curves))
        for index in range(mean.shape[1]):
            name = names[index] if index < len(names) else f"condition {index}"
            axis.plot(grid, smooth(mean[:, index], 5), label=name)
        axis.axvline(0.0, color="k", lw=0.8, ls="--")
        axis.set_title(f"{leg} lower leg lost ({len(curves)} episodes)", fontsize=9)
        axis.set_xlabel("time since the loss (s)")
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("condition likelihood")
    if drawn:
        axes[-1].legend(fontsize=6)
    figure.tight_layout()
    figure.savefig(out / "leg_loss_likelihoods.png", dpi=110)
    plt.close(figure)


MIRROR_ROWS = (
    ("default expert", DEFAULT_EXPERT),
    ("meta-trained", META_FOUR),
    ("meta-trained with mirrored data", META_FOUR_MIRRORED),
)
MIRROR_COLUMNS = (
    ("+3.5 N (to the left, as trained)", ""),
    (
        "−3.5 N (mirror image)",
        "{pushes: [{start_s: 0.0, duration_s: .inf, force_N: [0.0, -3.5, 0.0]}]}",
    ),
)


def _mirror_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(label, column, controller, "lateral_force", s, scenario_text=text)
        for label, controller in MIRROR_ROWS
        for column, text in MIRROR_COLUMNS
        for s in seeds(seed, episodes)
    ]


def _mirror_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    labels = [label for label, _ in MIRROR_ROWS]
    columns = [column for column, _ in MIRROR_COLUMNS]
    lines, summary = grid_table(rows, labels, columns, "controller")
    lines.append(
        "\nThe mirrored meta-model is meta-trained on the same experts' data and its mirror "
        "image (`mirror: true` in its recipe): the lateral force to the right and the blocked "
        "front-left hip become conditions of their own."
    )
    grouped_bar_plot(
        summary,
        labels,
        columns,
        out / "lateral_force_both_sides.png",
        "constant 3.5 N lateral force",
    )
    return "\n".join(lines), summary


register(
    Study(
        "amputation",
        "three legs (front-right lower leg missing): the default expert, the expert "
        "trained from scratch, and the stance and fine-tuning that make it walk",
        10,
        _amputation_tasks,
        _amputation_report,
    ),
    Study(
        "amputation_any_leg",
        "each of the four lower legs missing from the start: one controller for all, "
        "against stand and the default expert",
        10,
        _any_leg_tasks,
        _any_leg_report,
    ),
    leg_loss_study(
        "leg_loss",
        "a lower leg lost at 2–6 s of a walk on four legs: the three-legs meta-model "
        "recognising the loss and walking on",
        LEG_LOSS_ROWS + ANY_LEG_ABLATION_ROWS,
        leg_loss_time_s,
        "2.0–6.0 s",
    ),
    leg_loss_study(
        "leg_loss_late",
        "as leg_loss, with the loss at 1–8 s: early in the walk and late",
        (*LEG_LOSS_ROWS, *ANY_LEG_AFTER_LOSS_ROWS),
        late_leg_loss_time_s,
        "1.0–8.0 s",
    ),
    Study(
        "mirror_lateral_force",
        "the lateral force to the left (+3.5 N, trained) and to the right (−3.5 N): "
        "meta-trained with and without mirrored data",
        10,
        _mirror_tasks,
        _mirror_report,
    ),
)
