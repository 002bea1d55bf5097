"""Studies of the Unitree A1: its expert on flat ground against issue 23's target, and the
A1 meta-model against that expert on the 20 s sequence (the `expert` and `sequence`
studies' tasks and reports, for the A1's models and scenarios)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from drake_metaloco.studies.experts import conditions_report, conditions_tasks
from drake_metaloco.studies.meta import sequence_report, sequence_tasks
from drake_metaloco.studies.registry import Study, register
from drake_metaloco.studies.runner import EpisodeTask
from drake_metaloco.studies.stats import Rows

A1_EXPERT = "expert:a1"
#: Meta-trained on the A1 experts of flat ground, slippery ground and a blocked hip-pitch
#: motor (recipes/meta/a1_three_conditions.yaml).
META_A1_THREE = "meta:a1_three_conditions"
A1_EXPERT_LABEL = "A1 expert"
A1_EXPERT_CONDITIONS = ("a1",)
#: Issue 23's target for the A1 expert on flat ground: this far in 10 s on average, and
#: no episode with a fall.
A1_TARGET_DISTANCE_M = 3.0
A1_TARGET = {"a1": f"≥ {A1_TARGET_DISTANCE_M:.1f} m, no falls"}


def _a1_expert_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return conditions_tasks(A1_EXPERT_LABEL, A1_EXPERT, A1_EXPERT_CONDITIONS, episodes, seed)


def _a1_expert_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    lines, summary = conditions_report(
        rows,
        out,
        label=A1_EXPERT_LABEL,
        conditions=A1_EXPERT_CONDITIONS,
        reference=A1_TARGET,
        reference_column="target (issue 23)",
        title="A1 expert, 10 s episodes",
    )
    for condition in A1_EXPERT_CONDITIONS:
        if condition not in summary:
            continue
        cell = summary[condition]
        met = cell["distance_mean_m"] >= A1_TARGET_DISTANCE_M and cell["success_rate"] == 1.0
        cell["target_met"] = met
        lines.append(
            f"\n{condition}: the target (a mean distance of at least "
            f"{A1_TARGET_DISTANCE_M:.1f} m in 10 s, no episode with a fall) is "
            f"{'met' if met else 'not met'}."
        )
    return "\n".join(lines), summary


A1_SEQUENCE = "a1_sequence"
A1_SEQUENCE_ROWS = (("meta-trained", META_A1_THREE), (A1_EXPERT_LABEL, A1_EXPERT))


def _a1_sequence_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return sequence_tasks(A1_SEQUENCE_ROWS, A1_SEQUENCE, episodes, seed)


def _a1_sequence_report(rows: Rows, out: Path) -> tuple[str, dict[str, Any]]:
    meta, expert = (label for label, _ in A1_SEQUENCE_ROWS)
    lines, summary = sequence_report(
        rows,
        out,
        study_rows=A1_SEQUENCE_ROWS,
        scenario=A1_SEQUENCE,
        compared=(meta, expert),
        paper=None,
        likelihoods_title="A1 sequence: default → blocked hip (5 s) → slippery (10 s) → "
        "lateral force (15 s)",
        likelihoods_file="a1_sequence_condition_likelihoods.png",
    )
    if meta in summary and expert in summary:
        difference = summary[meta]["distance_mean_m"] - summary[expert]["distance_mean_m"]
        summary["distance_difference_m"] = difference
        lines.append(f"Mean distance, {meta} minus {expert}: {difference:+.2f} m.")
    lines.append(
        "\nThe meta-model's conditions are the A1's flat ground, slippery ground and blocked "
        "front-right hip-pitch motor; the lateral force of the last 5 s is none of them."
    )
    return "\n".join(lines), summary


register(
    Study(
        "a1_expert",
        f"the A1 expert on flat ground (scenario a1) against issue 23's target: "
        f"≥ {A1_TARGET_DISTANCE_M:.1f} m in 10 s, no falls",
        10,
        _a1_expert_tasks,
        _a1_expert_report,
    ),
    Study(
        A1_SEQUENCE,
        "the A1's 20 s sequence: the A1 meta-model (flat, slippery and blocked-motor "
        "experts) vs the A1 expert",
        10,  # per row: 20 s A1 episodes are slow on two cores; the p-value says enough
        _a1_sequence_tasks,
        _a1_sequence_report,
    ),
)
