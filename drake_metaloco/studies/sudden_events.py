"""Studies of what happens at once: a single hard push from each side, and a leg lost
mid-walk by an expert told of the loss (the upper bound for the meta controller)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from drake_metaloco.blocks.controllers.any_leg import ANY_LEG_FASTER_RECOVERY, ANY_LEG_PLANNER
from drake_metaloco.studies import stats
from drake_metaloco.studies.plots import bar_plot, grouped_bar_plot, likelihood_plot
from drake_metaloco.studies.registry import (
    DEFAULT_EXPERT,
    META_FOUR,
    Study,
    register,
    seeds,
)
from drake_metaloco.studies.runner import EpisodeTask
from drake_metaloco.studies.three_legs import (
    ANY_LEG_CONTROLLER,
    ANY_LEG_LABEL,
    META_THREE_LEGS,
    late_leg_loss_time_s,
    leg_loss_study,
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


def push_rows() -> tuple[tuple[str, str], ...]:
    """The `pushes` study's rows: (label, controller).

    The push scenario's controller (`scenarios.yaml`) is the pushed expert planning in a
    spread stance (`RobotDescription.spread_stance`), chosen on seeds 50-69 (not the
    study's): one 15 N push of 0.2 s at 2-8 s, 10 episodes per cell. Hip rolls 0.15 rad out:
    from either side 10 of 10 (0.0: 6 and 5 of 10), from behind 7 of 10; 0.25 rad: the
    same, 0.7 m less in 10 s. Hip pitches 0.1 rad fore and aft as well: from behind 10 of
    10 (0.1 rad the other way, feet drawn in: 2 of 10). Seeds 60-69 confirmed it: 19 or 20
    of 20 from each side and from behind over 50-69. The other rows take it apart.
    """
    from drake_metaloco.scenario import load_scenario

    pushed = load_scenario("push").controller
    expert, _, stance = pushed.partition("?")
    return (
        ("default expert", DEFAULT_EXPERT),
        ("default expert fine-tuned on pushes", expert),
        ("default expert, spread stance", f"{DEFAULT_EXPERT}?{stance}"),
        ("fine-tuned on pushes, hip rolls 0.15 rad out only", f"{expert}?hip_roll_out=0.15"),
        ("fine-tuned on pushes, spread stance (the push scenario's controller)", pushed),
    )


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
    for label, controller in push_rows():
        for s in seeds(seed, episodes):
            tasks.append(EpisodeTask(label, "push (4 × 10 N)", controller, "push", s))
            for direction in PUSH_DIRECTIONS:
                text = single_push_text(direction)
                tasks.append(EpisodeTask(label, direction, controller, "default", s, text))
    return tasks


def _push_columns() -> list[str]:
    return ["push (4 × 10 N)", *PUSH_DIRECTIONS]


def _push_report(rows: stats.Rows, out: Path) -> tuple[str, dict[str, Any]]:
    labels = [label for label, _ in push_rows()]
    columns = _push_columns()
    lines, summary = stats.grid_table(rows, labels, columns, "controller")
    low, high = PUSH_WINDOW_S
    lines.append(
        f"\nOne push of {PUSH_FORCE_N:g} N for {PUSH_DURATION_S:g} s on the base, at a time "
        f"drawn by seed in {low:g}–{high:g} s; the `push` scenario's four 10 N pushes at 2, "
        "4, 6 and 8 s beside it. Success: no fall in the episode."
    )
    grouped_bar_plot(
        summary, labels, columns, out / "distance_per_push.png", "one 15 N push of 0.2 s"
    )
    return "\n".join(lines), summary


#: The experts told of the loss (they read the amputation block's `amputated` output),
#: each losing the leg it was trained for.
#: The planner the told experts survive with: iCEM 200 × 2 × H 20 (8 000 model rows per
#: step, chosen on seeds 17000-17009: front right 9 of 10 against 6 with the shipped
#: 100 × 1 and 5 with 200 × 1; rear left 10 of 10).
TOLD_PLANNER = "?population=200&iterations=2"
#: The same at horizon 15 (6 000 rows): chosen on seeds 50-59 (`late_leg_loss_time_s`),
#: front right 9 of 10 against 8 at horizon 20 and 7 at horizon 10; rear left 10 of 10.
TOLD_PLANNER_H15 = "?" + "&".join(f"{key}={value}" for key, value in ANY_LEG_PLANNER.items())
TOLD_ROWS = tuple(
    row
    for leg, side in (("front_right", "front right"), ("rear_left", "rear left"))
    for row in (
        (f"told expert, {side}", f"expert:leg_loss_{leg}", (leg,)),
        (f"told expert, {side}, iCEM 200 × 2", f"expert:leg_loss_{leg}{TOLD_PLANNER}", (leg,)),
        (
            f"told expert trained longer, {side}, iCEM 200 × 2",
            f"expert:leg_loss_{leg}_long{TOLD_PLANNER}",
            (leg,),
        ),
        (
            f"told expert trained longer, {side}, iCEM 200 × 2 × H 15",
            f"expert:leg_loss_{leg}_long{TOLD_PLANNER_H15}",
            (leg,),
        ),
        (
            f"told expert trained longer, {side}, iCEM 200 × 2 × H 15, "
            "accelerating twice as fast after the loss",
            f"expert:leg_loss_{leg}_long{TOLD_PLANNER_H15}&{ANY_LEG_FASTER_RECOVERY}",
            (leg,),
        ),
    )
)


ALL_AT_ONCE = "all_at_once"
#: When the scenario's events happen (s): the push, the slippery ground, the leg lost.
ALL_AT_ONCE_EVENTS = (("push", 5.0), ("slippery", 10.0), ("rear-left leg lost", 14.0))
ALL_AT_ONCE_ROWS = (
    ("meta-trained, three legs", META_THREE_LEGS),
    ("meta-trained, four conditions", META_FOUR),
    ("default expert", DEFAULT_EXPERT),
    (ANY_LEG_LABEL, ANY_LEG_CONTROLLER),
)


def _all_at_once_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(label, ALL_AT_ONCE, controller, ALL_AT_ONCE, s, keep_series=True)
        for label, controller in ALL_AT_ONCE_ROWS
        for s in seeds(seed, episodes)
    ]


def _up_past(row: dict[str, Any], time_s: float) -> bool:
    """Whether the episode had not fallen by `time_s`."""
    fell_at = row.get("fell_at_s")
    return not row["fell"] or (fell_at not in (None, "") and float(fell_at) > time_s)


def _all_at_once_report(rows: stats.Rows, out: Path) -> tuple[str, dict[str, Any]]:
    lines = stats.table_head(
        "controller",
        "success",
        "distance in 20 s",
        *(f"up past the {name} ({time:g} s)" for name, time in ALL_AT_ONCE_EVENTS),
        "time up",
    )
    summary: dict[str, Any] = {}
    for label, cell in stats.one_scenario_cells(rows, ALL_AT_ONCE_ROWS, ALL_AT_ONCE):
        entry = summary[label] = stats.cell_summary(cell)
        survived = [
            sum(_up_past(row, time + 0.5) for row in cell) / len(cell)
            for _, time in ALL_AT_ONCE_EVENTS
        ]
        entry["survived_each_event"] = dict(
            zip((name for name, _ in ALL_AT_ONCE_EVENTS), survived, strict=True)
        )
        up = stats.mean_std(row["duration_s"] for row in cell)[0]
        lines.append(
            stats.table_row(
                label,
                stats.format_success(entry),
                stats.format_distance(entry),
                *(f"{share * 100:.0f} %" for share in survived),
                f"{up:.1f} s",
            )
        )
    groups = stats.group_rows(rows)
    first, default = ALL_AT_ONCE_ROWS[0][0], "default expert"
    if (first, ALL_AT_ONCE) in groups and (default, ALL_AT_ONCE) in groups:
        p = stats.welch_p_value(
            *([r["distance_m"] for r in groups[(label, ALL_AT_ONCE)]] for label in (first, default))
        )
        summary["p_value_distance"] = p
        lines.append(f"\nWelch t-test on distance, {first} vs default expert: p = {p:.2g}.")
    lines.append(
        "\nUp past an event: no fall before 0.5 s after it. An episode ends at a fall; its "
        "distance is counted up to it."
    )
    bar_plot(
        summary,
        out / "all_at_once_distance.png",
        "all at once: 20 s, push → slippery → rear-left leg lost",
        keys=[label for label, _ in ALL_AT_ONCE_ROWS if label in summary],
    )
    likelihood_plot(
        rows,
        first,
        out / "all_at_once_condition_likelihoods.png",
        "all at once: push (5 s) → slippery (10 s) → rear-left leg lost (14 s)",
    )
    return "\n".join(lines), summary


register(
    Study(
        ALL_AT_ONCE,
        "20 s of sudden events (a 12 N push, slippery ground, a rear leg lost): the meta "
        "controllers against the default expert",
        10,
        _all_at_once_tasks,
        _all_at_once_report,
    ),
    leg_loss_study(
        "leg_loss_told",
        "the upper bound: experts told of the loss when it happens, losing their leg at 1–8 s",
        TOLD_ROWS,
        late_leg_loss_time_s,
        "1.0–8.0 s",
        no_damage=False,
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
