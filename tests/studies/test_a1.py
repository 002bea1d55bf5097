"""The A1 studies: their tasks, a missing model refused by name, and both run end to end
on stand-ins for the A1's models (made by their recipes on tiny settings)."""

import csv
import dataclasses
import json
import shutil

import pytest

from drake_metaloco.blocks.controllers import ControllerError, registry
from drake_metaloco.scenario import load_scenario
from drake_metaloco.studies import evaluate as evaluate_program
from drake_metaloco.studies.evaluate import evaluate
from drake_metaloco.studies.registry import STUDIES, seeds


def test_the_a1_sequence_is_the_sequence_on_the_a1():
    sequence, a1_sequence = load_scenario("sequence"), load_scenario("a1_sequence")
    assert (sequence.robot, a1_sequence.robot) == ("spotmicro", "a1")
    for field in dataclasses.fields(sequence):
        if field.name not in ("robot", "description", "plant_config", "simulator_config"):
            assert getattr(a1_sequence, field.name) == getattr(sequence, field.name), field.name


def test_the_a1_studies_tasks():
    expert = STUDIES["a1_expert"].tasks(10, 0)
    assert [(t.row, t.column, t.controller, t.scenario) for t in expert] == [
        ("A1 expert", "a1", "expert:a1", "a1")
    ] * 10
    assert [t.seed for t in expert] == seeds(0, 10)
    assert STUDIES["a1_expert"].default_episodes == 10
    sequence = STUDIES["a1_sequence"].tasks(20, 0)
    assert STUDIES["a1_sequence"].default_episodes == 10
    assert {(t.row, t.controller) for t in sequence} == {
        ("meta-trained", "meta:a1_three_conditions"),
        ("A1 expert", "expert:a1"),
    }
    assert len(sequence) == 40 and all(t.scenario == t.column == "a1_sequence" for t in sequence)
    assert all(t.keep_series for t in sequence)  # the condition likelihoods' plot


@pytest.mark.parametrize(
    ("shipped", "missing"),
    [((), "no expert 'a1'"), (("a1",), "no meta-trained model 'a1_three_conditions'")],
)
def test_a_missing_a1_model_is_refused_by_name_before_any_episode(
    shipped, missing, tiny_a1_models, tmp_path, monkeypatch, capsys
):
    learned = tmp_path / "learned"
    for name in shipped:
        shutil.copytree(tiny_a1_models / "experts" / name, learned / "experts" / name)
    monkeypatch.setattr(registry, "learned_root", lambda kind: learned / kind)
    with pytest.raises(ControllerError, match=missing):
        evaluate("a1_sequence", episodes=1, out=tmp_path / "study", workers=1, progress=False)
    assert not (tmp_path / "study" / "episodes.csv").exists()
    argv = ["--study", "a1_sequence", "--episodes", "1", "--out", str(tmp_path / "cli")]
    assert evaluate_program.main([*argv, "--workers", "1"]) == 2
    assert missing in capsys.readouterr().err


def _run(study, tmp_path, episodes):
    out = tmp_path / study
    summary = evaluate(study, episodes=episodes, out=out, duration_s=0.2, workers=1, progress=False)
    with (out / "episodes.csv").open() as file:
        rows = list(csv.DictReader(file))
    tasks = STUDIES[study].tasks(episodes, 0)
    assert sorted(row["key"] for row in rows) == sorted(task.key for task in tasks)
    assert summary["episodes_run_this_run"] == len(tasks)
    return out, summary, (out / "report.md").read_text()


def test_the_a1_expert_study_runs_end_to_end(a1_models_shipped, tmp_path):
    out, summary, report = _run("a1_expert", tmp_path, 2)
    assert "| a1 | " in report and "| ≥ 3.0 m, no falls |" in report
    # 0.2 s episodes of a tiny model: far from 3 m.
    assert summary["a1"]["target_met"] is False and "is not met" in report
    assert (out / "distance_per_condition.png").is_file()


def test_the_a1_sequence_study_runs_end_to_end(a1_models_shipped, tmp_path):
    out, summary, report = _run("a1_sequence", tmp_path, 2)
    assert "| meta-trained | " in report and "| A1 expert | " in report
    assert f"meta-trained vs A1 expert: p = {summary['p_value_distance']:.2g}." in report
    assert "Mean distance, meta-trained minus A1 expert: " in report
    assert (out / "a1_sequence_condition_likelihoods.png").is_file()
    saved = json.loads((out / "summary.json").read_text())
    assert saved["meta-trained"]["episodes"] == saved["A1 expert"]["episodes"] == 2
