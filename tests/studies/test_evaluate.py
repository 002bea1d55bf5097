"""The evaluation command: a study's report, resumption, re-runs, bad input."""

import csv
from pathlib import Path

import pytest

from drake_metaloco.scenario import ScenarioError
from drake_metaloco.studies.evaluate import evaluate
from drake_metaloco.studies.registry import STUDIES
from drake_metaloco.studies.runner import EvaluationError
from drake_metaloco.studies.table import episode_outcomes
from drake_metaloco.studies.velocity import VELOCITY_SCENARIOS


def test_a_study_writes_its_report_and_skips_done_episodes(tmp_path, velocity_study):
    out = tmp_path / "velocity"
    summary = velocity_study(out)
    assert summary["episodes_run_this_run"] == 4
    with (out / "episodes.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert len(rows) == 4 and {r["column"] for r in rows} == set(VELOCITY_SCENARIOS)
    assert "| varying_velocity |" in (out / "report.md").read_text()
    assert (out / "velocity_tracking.png").is_file()
    assert velocity_study(out)["episodes_run_this_run"] == 0
    assert velocity_study(out, episodes=3)["episodes_run_this_run"] == 2
    row = rows[0]["row"]
    with pytest.raises(EvaluationError, match=f"valid rows: {row}"):
        evaluate("velocity_tracking", episodes=3, out=out, duration_s=0.3, rerun_rows=["nope"])
    assert len(episode_outcomes(out / "episodes.csv")) == 6
    rerun = velocity_study(out, episodes=3, rerun_rows=[row])
    assert rerun["episodes_run_this_run"] == 6
    assert len(episode_outcomes(out / "episodes.csv")) == 6
    cell = f"{row}|{VELOCITY_SCENARIOS[0]}"
    assert velocity_study(out, episodes=3, rerun_rows=[cell])["episodes_run_this_run"] == 3
    assert len(episode_outcomes(out / "episodes.csv")) == 6
    with pytest.raises(EvaluationError, match=r"no row or cell .*a cell is ROW\|COLUMN"):
        velocity_study(out, episodes=3, rerun_rows=[f"{row}|nowhere"])


@pytest.mark.parametrize(
    "options, message",
    [
        ({"episodes": 0}, r"--episodes must be in \[1, 1000\], got 0"),
        ({"seed": -1}, "--seed must be in"),
        ({"duration_s": 0.0}, "--duration must be positive and at most 3600 s, got 0.0"),
        ({"duration_s": 1e9}, "--duration must be positive and at most 3600 s, got 1000000000.0"),
        ({"duration_s": float("inf")}, "at most 3600 s, got inf"),
        ({"duration_s": float("nan")}, "at most 3600 s, got nan"),
        ({"executor": "dask"}, "unknown executor"),
    ],
)
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, options, message):
    with pytest.raises((EvaluationError, ScenarioError), match=message):
        evaluate("expert", out=tmp_path / "out", **options)
    assert not (tmp_path / "out").exists()


def test_unknown_executor_is_refused_before_any_episode(tmp_path, evaluate_cli):
    result = evaluate_cli("--study", "table1", "--executor", "dask", "--out", "out")
    assert result.returncode == 2
    assert "unknown executor 'dask'; valid: local, ray" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_study_exits_2(evaluate_cli):
    result = evaluate_cli("--study", "moon")
    assert result.returncode == 2 and "valid studies: " in result.stderr
    assert "Traceback" not in result.stderr
    listed = evaluate_cli("--list")
    assert [line.split()[0] for line in listed.stdout.splitlines()] == list(STUDIES)


def test_a_run_with_other_options_never_rewrites_a_results_folder(tmp_path, velocity_study):
    from drake_metaloco.studies.evaluate import default_output

    out = tmp_path / "velocity"
    velocity_study(out, episodes=2)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    for options, what in (
        ({"episodes": 2, "duration_s": 0.2}, "duration_s 0.3 there, 0.2 now"),
        ({"episodes": 2, "seed": 4}, "seed 0 there, 4 now"),
        ({"episodes": 1}, "episodes 2 there, 1 now"),
    ):
        with pytest.raises(EvaluationError, match=what):
            velocity_study(out, **options)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    # Left to choose, a run of other options gets a folder of its own.
    assert default_output("expert", 10, 0, None, 10) == Path("results/expert")
    assert default_output("expert", 3, 5, 2.0, 10) == Path(
        "results/expert-episodes3-seed5-duration2"
    )


def test_a_report_names_its_seeds_and_labels_a_shortened_run(tmp_path, velocity_study):
    velocity_study(tmp_path / "one", episodes=1)
    report = (tmp_path / "one" / "report.md").read_text()
    assert "1 episode per cell, seed 10000." in report and "1 episodes" not in report
    assert "**Shortened run:** episodes of 0.3 s" in report
    assert "± 0.00" not in report
