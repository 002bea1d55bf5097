"""Every study's report, from made-up episodes: a table row per cell, its plot, the paper's
figures beside ours (no episode runs)."""

import dataclasses

import pytest

from drake_metaloco.studies.meta import TABLE1_ROWS
from drake_metaloco.studies.paper import PAPER_EXPERT, PAPER_TABLE1
from drake_metaloco.studies.registry import STUDIES
from drake_metaloco.studies.three_legs import leg_loss_time_s


def _made_up_rows(study, episodes=2):
    """A row per task of the study, as `episodes.csv` gives it back."""
    rows = []
    for index, task in enumerate(study.tasks(episodes, 0)):
        rows.append(
            dataclasses.asdict(task)
            | {
                "key": task.key,
                "distance_m": 1.0 + 0.5 * (index % 3),
                "fell": index % 4 == 0,
                "desired_joint_jerk_rms": 1000.0 + index,
                "velocity_rmse_mps": 0.1,
                "mpc_step_ms_median": 12.0,
            }
        )
    return rows


#: Their plot is of the condition likelihoods over the episode: none without time series.
PLOTS_OF_SERIES_ONLY = {"sequence", "decreasing_friction", "a1_sequence"}
#: One controller over several scenarios: the table's lines are the scenarios (columns).
LINES_ARE_COLUMNS = {"expert", "velocity_tracking", "a1_expert", "one_controller"}


@pytest.mark.filterwarnings("ignore:No artists with labels")
@pytest.mark.parametrize("name", list(STUDIES))
def test_a_report_has_a_line_per_row_and_writes_its_plot(name, tmp_path):
    study = STUDIES[name]
    rows = _made_up_rows(study)
    body, summary = study.report(rows, tmp_path)
    lines = body.splitlines()
    assert lines[0].startswith("| ") and set(lines[1]) == {"|", "-"}
    assert lines[0].count("|") == lines[1].count("|")
    # A line of the table and an entry of the summary for each row (or column) of tasks.
    labels = {row["column" if name in LINES_ARE_COLUMNS else "row"] for row in rows}
    assert [label for label in labels if f"| {label} |" not in body] == []
    assert labels <= set(summary)
    assert "–" not in lines[2]  # every cell has episodes
    assert bool(list(tmp_path.glob("*.png"))) != (name in PLOTS_OF_SERIES_ONLY)


def test_the_paper_figures_are_printed_beside_ours(tmp_path):
    body, _ = STUDIES["expert"].report(_made_up_rows(STUDIES["expert"]), tmp_path)
    assert all(f"| {figure} |" in body for figure in PAPER_EXPERT.values())
    body, _ = STUDIES["table1"].report(_made_up_rows(STUDIES["table1"]), tmp_path)
    assert "| *paper* | *100 %, 3.2 ± 0.2* |" in body
    not_in_the_paper = [label for label, _ in TABLE1_ROWS if label not in PAPER_TABLE1]
    assert not_in_the_paper and body.count("| *paper* | *—* | *—* | *—* | *—* | |") == len(
        not_in_the_paper
    )


def test_a_cell_without_episodes_is_a_dash(tmp_path):
    rows = [r for r in _made_up_rows(STUDIES["mirror_lateral_force"]) if r["row"] != "meta-trained"]
    body, summary = STUDIES["mirror_lateral_force"].report(rows, tmp_path)
    assert "| meta-trained | – | – |" in body and "meta-trained" not in summary


def test_the_leg_is_lost_between_2_and_6_s():
    times = {leg_loss_time_s(seed) for seed in range(10_000, 10_100)}
    assert min(times) >= 2.0 and max(times) <= 6.0 and len(times) > 20
