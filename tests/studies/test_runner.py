"""Episode tasks and the executors: worker processes and Ray give one process's rows."""

import dataclasses
import importlib.util

import pytest

from drake_metaloco.studies.registry import STUDIES
from drake_metaloco.studies.runner import (
    EpisodeTask,
    EvaluationError,
    check_executor,
    series_file_name,
    task_fields,
)
from drake_metaloco.studies.table import episode_outcomes


def test_a_task_comes_back_from_its_row_and_names_its_series_file_safely():
    task = EpisodeTask("meta, μ 0.2", "−3.5 N", "meta:x", "default", 10_003, "{a: 1}", 0.5, True)
    row = dataclasses.asdict(task) | {"key": task.key, "distance_m": 1.0, "seed": 10_003.0}
    assert EpisodeTask(**task_fields(row)) == task
    assert task.series_name == series_file_name(task.key) == "meta__μ_0.2__3.5_N_10003.npz"
    assert EpisodeTask(**task_fields(row | {"scenario_text": None})).scenario_text == ""


def test_an_unknown_executor_is_refused():
    check_executor("local")
    if importlib.util.find_spec("ray") is not None:
        check_executor("ray")
    else:  # refused before any work, not at the first episode
        with pytest.raises(EvaluationError, match="--executor ray needs Ray: pip install"):
            check_executor("ray")
    with pytest.raises(EvaluationError, match="unknown executor 'dask'; valid: local, ray"):
        check_executor("dask")


def test_worker_processes_and_ray_give_the_same_episodes_as_one_process(tmp_path, velocity_study):
    pytest.importorskip("ray")
    velocity_study(tmp_path / "one", duration_s=0.2)
    velocity_study(tmp_path / "two", duration_s=0.2, workers=2)
    summary = velocity_study(tmp_path / "ray", duration_s=0.2, workers=2, executor="ray")

    one = episode_outcomes(tmp_path / "one" / "episodes.csv")
    assert len(one) == 4 and summary["episodes_run_this_run"] == 4
    assert len(STUDIES["velocity_tracking"].tasks(2, 0)) == 4
    assert episode_outcomes(tmp_path / "two" / "episodes.csv") == one
    assert episode_outcomes(tmp_path / "ray" / "episodes.csv") == one
    # Time series come back from Ray workers and are written by the driver.
    assert sorted(p.name for p in (tmp_path / "ray" / "series").iterdir()) == sorted(
        p.name for p in (tmp_path / "one" / "series").iterdir()
    )
    assert "a local Ray of 2 CPU(s)" in (tmp_path / "ray" / "report.md").read_text()
