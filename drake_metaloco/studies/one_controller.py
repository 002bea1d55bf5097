"""One controller for every condition, against the best specialist of each (issue 33).

Each cell is a condition a robot may meet without being told of it; its specialist is the
controller that was chosen for that condition alone (the scenario's, or the study's best
row). The `adaptive` controller must survive as often (at least 95 % where the specialist
does) and walk at least 95 % as far, in every cell.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.blocks.controllers import ADAPTIVE, ANY_LEG
from drake_metaloco.robots import robot_description
from drake_metaloco.studies import stats
from drake_metaloco.studies.plots import grouped_bar_plot
from drake_metaloco.studies.registry import DEFAULT_EXPERT, META_FOUR, Study, register, seeds
from drake_metaloco.studies.runner import EpisodeTask
from drake_metaloco.studies.sudden_events import PUSH_DURATION_S, PUSH_WINDOW_S
from drake_metaloco.studies.three_legs import late_leg_loss_time_s

STUDY = "one_controller"
SPECIALIST = "best specialist"
ROWS = (("adaptive", ADAPTIVE), (SPECIALIST, None), ("default expert", DEFAULT_EXPERT))
#: The targets: survival where the specialist survives this often, and the distance kept.
SURVIVAL_TARGET = 0.95
DISTANCE_SHARE_TARGET = 0.95
#: A blocked motor's angle off the nominal pose (rad), its magnitude drawn by seed.
FAULT_OFFSET_RAD = (0.3, 0.4)


@dataclasses.dataclass(frozen=True)
class Cell:
    """A condition: its scenario, the override a seed draws, its specialist."""

    name: str
    scenario: str
    specialist: str
    text: Callable[[int], str] = lambda seed: ""


def _push_controller() -> str:
    from drake_metaloco.scenario import load_scenario

    return load_scenario("push").controller


def _push_text(force_n: float, yaw_deg: float) -> Callable[[int], str]:
    fx = force_n * math.cos(math.radians(yaw_deg))
    fy = force_n * math.sin(math.radians(yaw_deg))
    low, high = PUSH_WINDOW_S
    return lambda seed: (
        f"{{pushes: [{{duration_s: {PUSH_DURATION_S}, force_N: [{fx:.6g}, {fy:.6g}, 0.0], "
        f"random_start_s: [{low}, {high}]}}]}}"
    )


def _leg_text(leg: str, time_s: Callable[[int], float]) -> Callable[[int], str]:
    return lambda seed: f"{{amputations: [{{leg: {leg}, start_s: {time_s(seed)}}}]}}"


def fault_text(joint: str, seed: int) -> str:
    """A blocked motor on `joint` at 0.3–0.4 rad off its nominal angle, either way (by
    seed); even seeds block it from the start, odd ones at a time in 1–8 s."""
    robot = robot_description()
    rng = np.random.default_rng([seed, 0xFA17])
    offset = rng.uniform(*FAULT_OFFSET_RAD) * rng.choice([-1.0, 1.0])
    angle = float(robot.nominal_joint_positions()[robot.joint_index(joint)] + offset)
    start = 0.0 if seed % 2 == 0 else round(float(rng.uniform(1.0, 8.0)), 2)
    return f"{{motor_faults: [{{joint: {joint}, angle_rad: {angle:.6g}, start_s: {start}}}]}}"


def cells() -> list[Cell]:
    """Every cell of the study, in the report's order."""
    robot = robot_description()
    pushed = _push_controller()
    table = [
        Cell(name, name, META_FOUR)
        for name in ("default", "slippery", "lateral_force", "damaged_motor", "sequence")
    ]
    pushes = [Cell("push scenario", "push", pushed)]
    pushes += [
        Cell(f"15 N push toward {yaw} deg", "default", pushed, _push_text(15.0, yaw))
        for yaw in range(0, 360, 45)
    ]
    pushes += [
        Cell(f"18 N push toward {yaw} deg", "default", pushed, _push_text(18.0, yaw))
        for yaw in (90, 270)
    ]
    legs = [
        Cell(f"{leg} lost at 1-8 s", "default", ANY_LEG, _leg_text(leg, late_leg_loss_time_s))
        for leg in robot.leg_names
    ]
    legs += [
        Cell(f"{leg} missing", "default", ANY_LEG, _leg_text(leg, lambda seed: 0.0))
        for leg in robot.leg_names
    ]
    faults = [
        Cell(f"{joint} blocked", "default", META_FOUR, lambda seed, j=joint: fault_text(j, seed))
        for joint in robot.joint_names
    ]
    rest = [
        Cell("all_at_once", "all_at_once", ANY_LEG),
        Cell("varying_velocity", "varying_velocity", DEFAULT_EXPERT),
        Cell("random_velocity", "random_velocity", DEFAULT_EXPERT),
    ]
    return table + pushes + legs + faults + rest


def _tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    tasks = []
    for cell in cells():
        for label, controller in ROWS:
            for s in seeds(seed, episodes):
                chosen = controller if controller is not None else cell.specialist
                tasks.append(EpisodeTask(label, cell.name, chosen, cell.scenario, s, cell.text(s)))
    return tasks


def _meets(ours: dict[str, Any], theirs: dict[str, Any]) -> bool:
    survival = min(SURVIVAL_TARGET, theirs["success_rate"]) if theirs["success_rate"] else 0.0
    distance = DISTANCE_SHARE_TARGET * theirs["distance_mean_m"]
    return ours["success_rate"] >= survival - 1e-9 and ours["distance_mean_m"] >= distance


def _report(rows: stats.Rows, out: Path) -> tuple[str, dict[str, Any]]:
    groups = stats.group_rows(rows)
    labels = [label for label, _ in ROWS]
    lines = stats.table_head("cell", "specialist", *labels, "target")
    summary: dict[str, Any] = {}
    met = 0
    measured = 0
    for cell in cells():
        entries = {
            label: stats.cell_summary(groups[(label, cell.name)])
            for label in labels
            if (label, cell.name) in groups
        }
        if not entries:
            continue
        summary[cell.name] = entries
        texts = [
            f"{stats.format_success(entries[label])}, {stats.format_distance(entries[label])}"
            if label in entries
            else "–"
            for label in labels
        ]
        verdict = "–"
        if labels[0] in entries and SPECIALIST in entries:
            measured += 1
            ok = _meets(entries[labels[0]], entries[SPECIALIST])
            met += ok
            verdict = "met" if ok else "**not met**"
            entries["target_met"] = ok
        lines.append(stats.table_row(cell.name, f"`{cell.specialist}`", *texts, verdict))
    by_row = {
        label: {name: entries[label] for name, entries in summary.items() if label in entries}
        for label in labels
    }
    grouped_bar_plot(
        by_row,
        labels,
        list(summary),
        out / "distance_per_cell.png",
        "one controller for every condition: distance in each cell",
        figsize=(max(9.0, 0.45 * len(summary)), 5.5),
        label_rotation=60.0,
    )
    summary["cells_meeting_target"] = met
    summary["cells_measured"] = measured
    lines.append(
        f"\nTarget met in {met} of {measured} cells: survival at least the specialist's (at "
        f"least {SURVIVAL_TARGET:.0%} where the specialist reaches it) and at least "
        f"{DISTANCE_SHARE_TARGET:.0%} of its distance. Blocked motors: "
        f"{FAULT_OFFSET_RAD[0]}–{FAULT_OFFSET_RAD[1]} rad off the nominal angle, either way, "
        "from the start (even seeds) or at 1–8 s (odd seeds)."
    )
    return "\n".join(lines), summary


#: The blocked motors that walked worst untrained (own seeds 50-51), each with the expert
#: trained on it: whether the fault can be walked at all, and how near `adaptive` comes.
FAULT_BOUNDS = (
    "blocked_rear_right_knee_bent",
    "blocked_front_right_knee_straight",
    "blocked_front_left_hip_pitch_forward",
)
BOUND_ROW = "expert trained on the fault"


def _bound_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    tasks = []
    for scenario in FAULT_BOUNDS:
        expert = "expert:fault_bound_" + scenario.removeprefix("blocked_")
        for label, controller in ((BOUND_ROW, expert), ("adaptive", ADAPTIVE)):
            for s in seeds(seed, episodes):
                tasks.append(EpisodeTask(label, scenario, controller, scenario, s))
    return tasks


def _bound_report(rows: stats.Rows, out: Path) -> tuple[str, dict[str, Any]]:
    labels = [BOUND_ROW, "adaptive"]
    lines, summary = stats.grid_table(rows, labels, list(FAULT_BOUNDS), "controller")
    lines.append(
        "\nEach scenario blocks one motor 0.35 rad off its nominal angle from the start "
        "(`scenarios.yaml`); the expert was fine-tuned there from the default expert, told "
        "of the fault (its box pinned at the blocked angle). `adaptive` never saw a fault "
        "on these joints, but its meta-model saw the front-right hip pitch's (the mirror of "
        "the front-left's)."
    )
    grouped_bar_plot(
        summary, labels, list(FAULT_BOUNDS), out / "distance_per_fault.png", "blocked motors"
    )
    return "\n".join(lines), summary


register(
    Study(
        "fault_upper_bounds",
        "the upper bound of three blocked motors: an expert trained on each, against the "
        "adaptive controller that never was",
        10,
        _bound_tasks,
        _bound_report,
    ),
    Study(
        STUDY,
        "one controller for every condition (the adaptive one) against each cell's "
        "specialist and the default expert",
        10,
        _tasks,
        _report,
    ),
)
