"""Studies of what happens at once: a single hard push from each side, and a leg lost
mid-walk by an expert told of the loss (the upper bound for the meta controller)."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from drake_metaloco.studies.plots import grouped_bar_plot
from drake_metaloco.studies.registry import DEFAULT_EXPERT, Study, register, seeds
from drake_metaloco.studies.runner import EpisodeTask
from drake_metaloco.studies.stats import Rows, grid_cell, group_rows, table_head, table_row
from drake_metaloco.studies.three_legs import (
    late_leg_loss_time_s,
    leg_loss_report,
    leg_loss_tasks,
)

PUSH_FORCE_N = 15.0
PUSH_DURATION_S = 0.2
PUSH_WINDOW_S = (2.0, 8.0)
#: Where the push comes from, and its force's direction in the world frame (x forward,
#: y to the robot's left): pushed from the left is a force to the right.
PUSH_DIRECTIONS = {
    "from the left": (0.0, -1.0),
    "from the right": (0.0, 1.0),
    "from behind": (1.0, 0.0),
}
PUSH_ROWS = (("default expert", DEFAULT_EXPERT),)


def single_push_text(direction: str) -> str:
    """The scenario override of one 15 N push of 0.2 s from `direction`, at a time in
    2–8 s drawn by seed (`PushConfig.random_start_s`)."""
    fx, fy = (PUSH_FORCE_N * c for c in PUSH_DIRECTIONS[direction])
    low, high = PUSH_WINDOW_S
    return (
        f"{{pushes: [{{duration_s: {PUSH_DURATION_S}, force_N: [{fx}, {fy}, 0.0], "
        f"random_start_s: [{low}, {high}]}}]}}"
    )


def _push_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    tasks = []
    for label, controller in PUSH_ROWS:
        for s in seeds(seed, episodes):
            tasks.append(EpisodeTask(label, "push (4 × 10 N)", controller, "push", s))
            for direction in PUSH_DIRECTIONS:
                text = single_push_text(direction)
                tasks.append(EpisodeTask(label, direction, controller, "default", s, text))
    return tasks


def _push_columns() -> list[str]:
    return ["push (4 × 10 N)", *PUSH_DIRECTIONS]


def _push_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    columns = _push_columns()
    lines = table_head("controller", *columns)
    summary: dict[str, Any] = {}
    for label, _ in PUSH_ROWS:
        lines.append(table_row(label, *(grid_cell(groups, summary, label, c) for c in columns)))
    low, high = PUSH_WINDOW_S
    lines.append(
        f"\nOne push of {PUSH_FORCE_N:g} N for {PUSH_DURATION_S:g} s on the base, at a time "
        f"drawn by seed in {low:g}–{high:g} s; the `push` scenario's four 10 N pushes at 2, "
        "4, 6 and 8 s beside it. Success: no fall in the episode."
    )
    grouped_bar_plot(
        summary,
        [label for label, _ in PUSH_ROWS],
        columns,
        out / "distance_per_push.png",
        "one 15 N push of 0.2 s",
    )
    return "\n".join(lines), summary


#: The experts told of the loss (they read the amputation block's `amputated` output),
#: each losing the leg it was trained for.
TOLD_ROWS = (
    ("told expert, front right", "expert:leg_loss_front_right", ("front_right",)),
    ("told expert, rear left", "expert:leg_loss_rear_left", ("rear_left",)),
)


register(
    Study(
        "leg_loss_told",
        "the upper bound: experts told of the loss when it happens, losing their leg at 1–8 s",
        10,
        functools.partial(
            leg_loss_tasks, TOLD_ROWS, loss_time=late_leg_loss_time_s, no_damage=False
        ),
        functools.partial(
            leg_loss_report,
            labels=[label for label, _, _ in TOLD_ROWS],
            loss_time=late_leg_loss_time_s,
            times_text="1.0–8.0 s",
        ),
    ),
    Study(
        "pushes",
        "one 15 N push of 0.2 s from the left, the right and behind at 2–8 s, and the push "
        "scenario: the default controller",
        10,
        _push_tasks,
        _push_report,
    ),
)
