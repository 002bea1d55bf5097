"""The sudden-events studies: a single push from each side, and a leg lost at 1-8 s."""

import csv

import numpy as np
import pytest

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.scenario import load_scenario
from drake_metaloco.studies.evaluate import evaluate
from drake_metaloco.studies.registry import STUDIES
from drake_metaloco.studies.sudden_events import PUSH_DIRECTIONS, single_push_text
from drake_metaloco.studies.three_legs import late_leg_loss_time_s


def _drawn_push(direction: str, seed: int) -> tuple[float, np.ndarray]:
    scenario = load_scenario("default", text=single_push_text(direction))
    built = MakeScenarioDiagram(scenario, make_controller("stand"))
    context = built.diagram.CreateDefaultContext()
    built.SetSeed(context, seed)
    push = built.diagram.GetSubsystemByName("push")
    ((start_s, _, force),) = push.pushes(push.GetMyContextFromRoot(context))
    return start_s, force


@pytest.mark.parametrize("direction", list(PUSH_DIRECTIONS))
def test_a_single_push_comes_from_its_side_at_a_time_drawn_in_2_to_8_s(direction):
    draws = [_drawn_push(direction, seed) for seed in range(10_000, 10_010)]
    starts = [start for start, _ in draws]
    assert all(2.0 <= start <= 8.0 for start in starts) and len(set(starts)) > 5
    again = _drawn_push(direction, 10_003)
    assert again[0] == draws[3][0] and again[1] == pytest.approx(draws[3][1])
    expected = 15.0 * np.array([*PUSH_DIRECTIONS[direction], 0.0])
    assert all(force == pytest.approx(expected) for _, force in draws)


def test_the_push_scenario_walks_in_the_spread_stance_and_its_rows_take_it_apart():
    from drake_metaloco.programs.simulate import scenario_controller
    from drake_metaloco.robots import robot_description
    from drake_metaloco.studies.sudden_events import push_rows

    controller = make_controller(scenario_controller(load_scenario("push")))
    spread = robot_description("spotmicro").spread_stance(0.15, 0.1)
    np.testing.assert_allclose(controller.config.nominal_joint_positions, spread)
    rows = dict(push_rows())
    assert rows["fine-tuned on pushes, spread stance (the push scenario's controller)"] == (
        scenario_controller(load_scenario("push"))
    )
    nominal = make_controller(rows["default expert fine-tuned on pushes"])
    assert nominal.config.nominal_joint_positions is None  # the robot's nominal pose
    default_spread = make_controller(rows["default expert, spread stance"])
    np.testing.assert_allclose(default_spread.config.nominal_joint_positions, spread)


def test_the_late_leg_loss_is_drawn_over_1_to_8_s():
    times = {late_leg_loss_time_s(seed) for seed in range(10_000, 10_100)}
    assert min(times) >= 1.0 and max(times) <= 8.0 and len(times) > 40
    assert min(times) < 2.0 and max(times) > 6.0  # earlier and later than leg_loss


@pytest.mark.parametrize("study", ["pushes", "leg_loss_late", "leg_loss_told", "all_at_once"])
def test_a_sudden_events_study_runs_end_to_end(study, tmp_path, default_expert):
    out = tmp_path / study
    summary = evaluate(study, episodes=1, out=out, duration_s=0.2, workers=1, progress=False)
    tasks = STUDIES[study].tasks(1, 0)
    with (out / "episodes.csv").open() as file:
        rows = list(csv.DictReader(file))
    # Every episode of the study ran once, and its report has a line for each of its rows.
    assert sorted(row["key"] for row in rows) == sorted(task.key for task in tasks)
    assert summary["episodes_run_this_run"] == len(tasks)
    report = (out / "report.md").read_text()
    assert all(f"| {task.row} |" in report for task in tasks)
    assert list(out.glob("*.png"))
