"""The leg-loss detector on recorded episodes: it flags the lost leg one control step after
the loss, and never a leg of a robot on four legs (walking, standing, a blocked motor)."""

import numpy as np
import pytest

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.blocks.leg_loss_detector import LegLossDetector, LegLossDetectorConfig
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import load_scenario

LOSS_S = 0.6


def _recorded(controller: str, scenario: str, text: str | None = None, seed: int = 3):
    log = EpisodeRunner(
        MakeScenarioDiagram(load_scenario(scenario, text=text), make_controller(controller))
    ).run(duration_s=1.2, seed=seed, stop_on_fall=False)
    return log


def _replay(log, config: LegLossDetectorConfig | None = None) -> np.ndarray:
    """The detector's `lost_legs` at each control step of `log`, fed as in the diagram:
    the observation now and the target the controller holds (its last action)."""
    detector = LegLossDetector(config)
    context = detector.CreateDefaultContext()
    nominal = robot_description().nominal_joint_positions()
    held = [nominal, *log.actions]
    flags = []
    for step, observation in enumerate(log.observations):
        context.SetTime(step * CONTROL_PERIOD_S)
        detector.GetInputPort("observation").FixValue(context, observation)
        detector.GetInputPort("desired_joint_positions").FixValue(context, held[step])
        flags.append(detector.GetOutputPort("lost_legs").Eval(context).copy())
        update = detector.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update)
    return np.array(flags)


@pytest.mark.parametrize(
    "leg, confirmed, delay",
    [("front_left", False, 0), ("rear_right", False, 0), ("front_left", True, 1)],
)
def test_a_lost_leg_is_flagged_at_the_loss_or_a_step_later_and_no_other(leg, confirmed, delay):
    log = _recorded("random", "default", f"{{amputations: [{{leg: {leg}, start_s: {LOSS_S}}}]}}")
    flags = _replay(log, LegLossDetectorConfig(confirm_with_position=confirmed))
    found = round(LOSS_S / CONTROL_PERIOD_S) + delay
    index = robot_description().leg_names.index(leg)
    assert not flags[:found].any()  # nothing before
    assert flags[found:, index].all()  # then, and latched
    assert np.delete(flags, index, axis=1).sum() == 0


def test_a_leg_missing_from_the_start_is_flagged_at_the_first_step_its_target_moves():
    log = _recorded("random", "amputation")
    flags = _replay(log)
    robot = robot_description()
    index = robot.leg_names.index("front_right")
    knee = robot.knee_indices[index]
    held = np.vstack([robot.nominal_joint_positions(), log.actions])[:, knee]
    moved = np.abs(np.diff(held)) >= LegLossDetectorConfig().moved_target_rad
    first = 1 + int(np.argmax(moved))  # the step whose held target moved
    assert first <= 3
    assert not flags[:first].any()
    assert flags[first:, index].all()


@pytest.mark.parametrize(
    "controller, scenario",
    [("random", "default"), ("stand", "default"), ("random", "damaged_motor")],
)
def test_no_leg_is_flagged_on_four_legs(controller, scenario):
    log = _recorded(controller, scenario)
    assert _replay(log).sum() == 0
    assert _replay(log, LegLossDetectorConfig(confirm_with_position=True)).sum() == 0


def test_a_knee_stopping_counts_only_while_its_target_moves():
    log = _recorded(
        "random", "default", f"{{amputations: [{{leg: front_left, start_s: {LOSS_S}}}]}}"
    )
    deaf = LegLossDetectorConfig(moved_target_rad=10.0)  # no target moves this far
    assert _replay(log, deaf).sum() == 0


def test_the_detection_step_is_kept_in_the_state():
    detector = LegLossDetector()
    context = detector.CreateDefaultContext()
    assert set(detector.detected_at_step(context).values()) == {None}
