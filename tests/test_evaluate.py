"""The evaluation command: studies, resumption, statistics, bad input."""

import csv
import subprocess
import sys

import numpy as np
import pytest

from drake_metaloco import evaluate as evaluation
from drake_metaloco.blocks.controllers.mpc import shipped_experts

needs_default_expert = pytest.mark.skipif(
    "default" not in shipped_experts(), reason="no shipped default expert"
)


def test_welch_p_value_and_summary():
    rng = np.random.default_rng(0)
    same = evaluation.welch_p_value(rng.normal(0, 1, 50), rng.normal(0, 1, 50))
    different = evaluation.welch_p_value(rng.normal(0, 1, 50), rng.normal(2, 1, 50))
    assert same > 0.01 and different < 1e-6
    rows = [
        {"distance_m": d, "fell": f, "desired_joint_jerk_rms": 1.0}
        for d, f in [(3.0, False), (1.0, True), (2.0, False)]
    ]
    summary = evaluation.cell_summary(rows)
    assert summary["success_rate"] == pytest.approx(2 / 3)
    assert summary["distance_mean_m"] == pytest.approx(2.0)
    assert summary["distance_std_m"] == pytest.approx(1.0)


@needs_default_expert
def test_a_study_writes_its_report_and_skips_done_episodes(tmp_path):
    out = tmp_path / "velocity"
    summary = evaluation.evaluate(
        "velocity_tracking", episodes=2, out=out, workers=1, duration_s=0.3, progress=False
    )
    assert summary["episodes_run_this_run"] == 4
    with (out / "episodes.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert len(rows) == 4 and {r["column"] for r in rows} == set(evaluation.VELOCITY_SCENARIOS)
    assert "| varying_velocity |" in (out / "report.md").read_text()
    assert (out / "velocity_tracking.png").is_file()
    again = evaluation.evaluate(
        "velocity_tracking", episodes=2, out=out, workers=1, duration_s=0.3, progress=False
    )
    assert again["episodes_run_this_run"] == 0
    more = evaluation.evaluate(
        "velocity_tracking", episodes=3, out=out, workers=1, duration_s=0.3, progress=False
    )
    assert more["episodes_run_this_run"] == 2
    row = rows[0]["row"]
    with pytest.raises(evaluation.EvaluationError, match=f"valid rows: {row}"):
        evaluation.evaluate("velocity_tracking", episodes=3, out=out, rerun_rows=["nope"])
    assert len(evaluation.episode_outcomes(out / "episodes.csv")) == 6
    rerun = evaluation.evaluate(
        "velocity_tracking",
        episodes=3,
        out=out,
        workers=1,
        duration_s=0.3,
        progress=False,
        rerun_rows=[row],
    )
    assert rerun["episodes_run_this_run"] == 6
    assert len(evaluation.episode_outcomes(out / "episodes.csv")) == 6


@needs_default_expert
def test_worker_processes_and_ray_give_the_same_episodes_as_one_process(tmp_path):
    pytest.importorskip("ray")
    kwargs = dict(episodes=2, duration_s=0.2, progress=False)
    evaluation.evaluate("velocity_tracking", out=tmp_path / "one", workers=1, **kwargs)
    evaluation.evaluate("velocity_tracking", out=tmp_path / "two", workers=2, **kwargs)
    summary = evaluation.evaluate(
        "velocity_tracking", out=tmp_path / "ray", workers=2, executor="ray", **kwargs
    )

    one = evaluation.episode_outcomes(tmp_path / "one" / "episodes.csv")
    assert len(one) == 4 and summary["episodes_run_this_run"] == 4
    assert evaluation.episode_outcomes(tmp_path / "two" / "episodes.csv") == one
    assert evaluation.episode_outcomes(tmp_path / "ray" / "episodes.csv") == one
    # Time series come back from Ray workers and are written by the driver.
    assert sorted(p.name for p in (tmp_path / "ray" / "series").iterdir()) == sorted(
        p.name for p in (tmp_path / "one" / "series").iterdir()
    )
    assert "a local Ray of 2 CPU(s)" in (tmp_path / "ray" / "report.md").read_text()


def test_unknown_executor_is_refused_before_any_episode(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_metaloco.evaluate",
            "--study",
            "table1",
            "--executor",
            "dask",
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "unknown executor 'dask'; valid: local, ray" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_study_exits_2(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "drake_metaloco.evaluate", "--study", "moon"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "valid studies: " in result.stderr
    assert "Traceback" not in result.stderr
    listed = subprocess.run(
        [sys.executable, "-m", "drake_metaloco.evaluate", "--list"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert [line.split()[0] for line in listed.stdout.splitlines()] == list(evaluation.STUDIES)


def test_a_new_column_rewrites_the_table_without_changing_earlier_values(tmp_path):
    table = evaluation.EpisodeTable(tmp_path / "episodes.csv")
    table.append({"key": "a", "evaluations": 10000, "distance_m": 3.25})
    table.append({"key": "b", "evaluations": 10000, "distance_m": 1.0, "rmse": 0.1})
    with (tmp_path / "episodes.csv").open() as file:
        written = {row["key"]: row for row in csv.DictReader(file)}
    assert written["a"] == {"key": "a", "evaluations": "10000", "distance_m": "3.25", "rmse": ""}
    assert written["b"]["evaluations"] == "10000"
    outcomes = evaluation.episode_outcomes(tmp_path / "episodes.csv")
    assert outcomes["a"] == {"key": "a", "evaluations": 10000.0, "distance_m": 3.25, "rmse": None}
    again = evaluation.EpisodeTable(tmp_path / "episodes.csv")
    assert again.done_keys == {"a", "b"} and again.rows[0]["distance_m"] == 3.25
