"""The one-controller study: its cells cover every condition the issue lists, each seed's
override is a valid scenario, the verdict follows the targets, and it runs end to end."""

import numpy as np
import pytest

from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import load_scenario
from drake_metaloco.studies import one_controller
from drake_metaloco.studies.evaluate import evaluate

ROBOT = robot_description()


def test_the_cells_cover_every_condition_and_every_override_loads():
    cells = one_controller.cells()
    names = [cell.name for cell in cells]
    assert len(names) == len(set(names))
    assert sum("blocked" in name for name in names) == ROBOT.num_joints
    assert sum(name.startswith("15 N push") for name in names) == 8
    assert sum(name.endswith("missing") for name in names) == len(ROBOT.leg_names)
    for cell in cells:
        for seed in (10_000, 10_001):
            load_scenario(cell.scenario, text=cell.text(seed) or None)  # raises if invalid


@pytest.mark.parametrize("joint", ["rear_left_hip_pitch", "front_right_knee"])
def test_a_blocked_motor_is_03_to_04_rad_off_nominal_from_the_start_or_mid_walk(joint):
    nominal = ROBOT.nominal_joint_positions()[ROBOT.joint_index(joint)]
    starts, signs = set(), set()
    for seed in range(10_000, 10_020):
        fault = load_scenario("default", text=one_controller.fault_text(joint, seed)).motor_faults
        (fault,) = fault
        assert 0.3 <= abs(fault.angle_rad - nominal) <= 0.4
        starts.add(fault.start_s == 0.0)
        signs.add(np.sign(fault.angle_rad - nominal))
        assert (fault.start_s == 0.0) == (seed % 2 == 0)
    assert starts == {True, False} and signs == {-1.0, 1.0}


def _summary(success: float, distance: float) -> dict:
    return {"success_rate": success, "distance_mean_m": distance}


def test_the_target_is_the_specialists_survival_capped_at_95_percent_and_95_percent_distance():
    meets = one_controller._meets
    assert meets(_summary(0.95, 3.8), _summary(1.0, 4.0))
    assert not meets(_summary(0.9, 4.0), _summary(1.0, 4.0))
    assert not meets(_summary(1.0, 3.7), _summary(1.0, 4.0))
    assert meets(_summary(0.6, 3.0), _summary(0.6, 3.0))  # below 95 %: the specialist's
    assert not meets(_summary(0.5, 3.0), _summary(0.6, 3.0))


def test_the_study_runs_end_to_end_on_tiny_settings(tmp_path, monkeypatch):
    tiny = "population=16&iterations=1&horizon=3"
    cells = {cell.name: cell for cell in one_controller.cells()}
    chosen = [cells["rear_left_hip_pitch blocked"], cells["rear_right missing"]]
    monkeypatch.setattr(one_controller, "cells", lambda: chosen)
    monkeypatch.setattr(
        one_controller,
        "ROWS",
        (("adaptive", f"adaptive?{tiny}"), (one_controller.SPECIALIST, None), ("stand", "stand")),
    )
    summary = evaluate(
        one_controller.STUDY, episodes=1, out=tmp_path / "study", duration_s=0.1, progress=False
    )
    report = (tmp_path / "study" / "report.md").read_text()
    assert "| rear_left_hip_pitch blocked |" in report and "| rear_right missing |" in report
    assert summary["cells_measured"] == 2 and summary["episodes_run_this_run"] == 6
