"""The studies by name: the `Study` record, the mapping, and what their tasks share."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from drake_metaloco.studies.runner import EpisodeTask, EvaluationError


@dataclasses.dataclass
class Study:
    name: str
    description: str
    default_episodes: int
    tasks: Callable[[int, int], list[EpisodeTask]]
    report: Callable[[list[dict[str, Any]], Path], tuple[str, dict[str, Any]]]


#: The order `--list` (and an unknown study's error) shows the studies in.
LISTED = (
    "expert",
    "amputation",
    "amputation_any_leg",
    "leg_loss",
    "leg_loss_late",
    "leg_loss_told",
    "pushes",
    "all_at_once",
    "one_controller",
    "fault_upper_bounds",
    "mirror_lateral_force",
    "sampling_ablation",
    "velocity_tracking",
    "planners",
    "horizon_sweep",
    "table1",
    "sequence",
    "decreasing_friction",
    "friction_sweep",
    "a1_expert",
    "a1_sequence",
)

#: Every study by name, in the order of LISTED; each study module registers its own.
STUDIES: dict[str, Study] = {}


def register(*studies: Study) -> None:
    for study in studies:
        if study.name not in LISTED or study.name in STUDIES:
            raise ValueError(f"study {study.name!r} is registered twice or not in LISTED")
        STUDIES[study.name] = study
    ordered = sorted(STUDIES.values(), key=lambda study: LISTED.index(study.name))
    STUDIES.clear()
    STUDIES.update((study.name, study) for study in ordered)


def get_study(name: str) -> Study:
    if name not in STUDIES:
        raise EvaluationError(f"unknown study {name!r}; valid studies: {', '.join(STUDIES)}")
    return STUDIES[name]


# What the studies' tasks share ---------------------------------------------------------

DEFAULT_EXPERT = "expert:default"
META_FOUR = "meta:four_conditions"
META_FOUR_MIRRORED = "meta:four_conditions_mirrored"


def seeds(seed: int, episodes: int) -> list[int]:
    """A cell's episode seeds: seed * 1000 + 10 000 + episode."""
    return [seed * 1000 + 10_000 + episode for episode in range(episodes)]


def one_scenario_tasks(
    rows: Iterable[tuple[str, str]], scenario: str, episodes: int, seed: int
) -> list[EpisodeTask]:
    """Each (label, controller) row in one scenario, its column, over the study's seeds."""
    return [
        EpisodeTask(label, scenario, controller, scenario, s)
        for label, controller in rows
        for s in seeds(seed, episodes)
    ]
