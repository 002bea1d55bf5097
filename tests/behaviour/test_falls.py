"""A fall is detected where the robot certainly falls, and not where it stands; the
optimised three-legged stance stands where the nominal pose falls."""

import numpy as np
import pytest

from drake_metaloco import episode as episode_module
from drake_metaloco.blocks.controllers.simple import StandController
from drake_metaloco.blocks.observation import PITCH, ROLL
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.planning.reward import FALL_TILT
from drake_metaloco.programs.stance import optimize_three_leg_stance
from drake_metaloco.scenario import load_scenario

#: 80 N from the side for 0.3 s: 3.5 times the robot's weight, far beyond what its
#: feet (μ 0.8) can hold; it is thrown onto its side.
SIDE_BLOW = "pushes: [{start_s: 0.2, duration_s: 0.3, force_N: [0.0, 80.0, 0.0]}]"


def tilt(observations: np.ndarray) -> np.ndarray:
    return np.maximum(np.abs(observations[:, ROLL]), np.abs(observations[:, PITCH]))


def test_a_side_blow_of_80_n_is_detected_as_a_fall_during_the_blow(episode):
    log, metrics = episode("default", "stand", SIDE_BLOW, duration_s=1.5)
    assert log.fell and metrics["fell"]
    assert 0.2 < log.fell_at_s <= 0.5 + 0.02  # while the blow lasts
    assert log.times_s[-1] == pytest.approx(log.fell_at_s)  # the episode stops there
    assert episode_module.has_fallen(log.observations[-1])
    assert not episode_module.has_fallen(log.observations[0])
    # Without stopping it ends on its side: rolled far past the fall tilt, to the left
    # of where it stood (the blow pushes towards +y).
    log, _ = episode("default", "stand", SIDE_BLOW, duration_s=1.5, stop_on_fall=False)
    assert log.fell
    assert abs(log.observations[-1, ROLL]) > 1.2 > FALL_TILT
    assert log.base_positions[-1, 1] - log.base_positions[0, 1] > 0.1


def test_standing_on_flat_ground_is_not_a_fall(episode):
    log, metrics = episode("default", "stand", duration_s=3.0, stop_on_fall=False)
    assert not log.fell and not metrics["fell"] and log.fell_at_s is None
    assert log.times_s[-1] == pytest.approx(3.0)
    assert tilt(log.observations).max() < 0.05
    assert not any(episode_module.has_fallen(o) for o in log.observations)


@pytest.mark.parametrize("leg", ["rear_left", "rear_right"])
def test_the_three_legged_stance_stands_where_the_nominal_pose_falls(leg):
    # With a rear lower leg gone the centre of mass is outside the three feet at the
    # nominal pose (by ~10 mm) and inside them at the optimised stance (by > 40 mm).
    # `stand` takes a stance only as StandController(nominal_joint_positions=...): the
    # controller name "stand" has no option for it.
    scenario = load_scenario("default", text=f"amputations: [{{leg: {leg}, start_s: 0.0}}]")

    def stand(pose=None):
        controller = StandController(nominal_joint_positions=pose)
        return EpisodeRunner(MakeScenarioDiagram(scenario, controller)).run(duration_s=3.0)

    nominal = stand()
    assert nominal.fell and nominal.fell_at_s < 1.0
    stance = stand(optimize_three_leg_stance(leg).joint_positions)
    assert not stance.fell and stance.times_s[-1] == pytest.approx(3.0)
    assert tilt(stance.observations).max() < 0.3
    assert stance.observations[-1, 33] > 0.12  # the base still up at standing height
