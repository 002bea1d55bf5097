"""The motor-fault detector on recorded episodes: a blocked joint is flagged at the step
it locks, only while it is locked, and a healthy walk flags nothing; a knee blocked far
from its nominal angle is a fault, not a lost leg."""

import numpy as np
import pytest

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.blocks.leg_loss_detector import LegLossDetector, LegLossDetectorConfig
from drake_metaloco.blocks.motor_fault_detector import MotorFaultDetector
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import load_scenario

FAULT_S = 0.6
ROBOT = robot_description()


def _recorded(text: str | None = None, controller: str = "random", seed: int = 3):
    scenario = load_scenario("default", text=text)
    return EpisodeRunner(MakeScenarioDiagram(scenario, make_controller(controller))).run(
        duration_s=1.2, seed=seed, stop_on_fall=False
    )


def _fault(joint: str, offset_rad: float, start_s: float = FAULT_S, end_s: float | None = None):
    angle = ROBOT.nominal_joint_positions()[ROBOT.joint_index(joint)] + offset_rad
    end = "" if end_s is None else f", end_s: {end_s}"
    return f"{{motor_faults: [{{joint: {joint}, angle_rad: {angle}, start_s: {start_s}{end}}}]}}"


def _replay(log, detector, output: str) -> np.ndarray:
    """`detector`'s `output` at each control step of `log`, fed as in the diagram: the
    observation now and the target the controller holds (its last action)."""
    context = detector.CreateDefaultContext()
    held = [ROBOT.nominal_joint_positions(), *log.actions]
    flags = []
    for step, observation in enumerate(log.observations):
        context.SetTime(step * CONTROL_PERIOD_S)
        detector.GetInputPort("observation").FixValue(context, observation)
        detector.GetInputPort("desired_joint_positions").FixValue(context, held[step])
        flags.append(detector.GetOutputPort(output).Eval(context).copy())
        context.SetDiscreteState(detector.EvalUniquePeriodicDiscreteUpdate(context))
    return np.array(flags)


@pytest.mark.parametrize(
    "joint, offset_rad",
    [
        ("rear_left_hip_pitch", -0.35),  # the mirror of no trained fault
        ("front_left_hip_roll", 0.3),
        ("rear_right_knee", -0.35),
    ],
)
def test_a_blocked_joint_is_flagged_at_the_step_it_locks_and_no_other(joint, offset_rad):
    flags = _replay(
        _recorded(_fault(joint, offset_rad)), MotorFaultDetector(ROBOT), "blocked_joints"
    )
    found = round(FAULT_S / CONTROL_PERIOD_S)
    index = ROBOT.joint_index(joint)
    assert not flags[:found].any()
    assert flags[found:, index].all()  # and held while the joint stays locked
    assert np.delete(flags, index, axis=1).sum() == 0


def test_a_motor_free_again_is_no_longer_flagged():
    log = _recorded(_fault("front_right_hip_pitch", 0.3, start_s=0.3, end_s=0.7))
    flags = _replay(log, MotorFaultDetector(ROBOT), "blocked_joints")
    index = ROBOT.joint_index("front_right_hip_pitch")
    assert flags[round(0.3 / CONTROL_PERIOD_S) : round(0.7 / CONTROL_PERIOD_S), index].all()
    assert not flags[round(0.8 / CONTROL_PERIOD_S) :, index].any()


def test_no_joint_is_flagged_on_a_healthy_walk():
    assert _replay(_recorded(), MotorFaultDetector(ROBOT), "blocked_joints").sum() == 0


def test_a_knee_blocked_far_from_its_nominal_angle_is_a_fault_not_a_lost_leg():
    log = _recorded(_fault("rear_right_knee", -0.35))
    telling = LegLossDetector(LegLossDetectorConfig(blocked_knee_offset_rad=0.27))
    assert _replay(log, telling, "lost_legs").sum() == 0
    assert _replay(log, LegLossDetector(), "lost_legs")[:, 3].any()  # without the rule: lost
    # A lost lower leg's knee locks where the gait left it, near nominal: still a loss.
    amputated = _recorded(f"{{amputations: [{{leg: rear_right, start_s: {FAULT_S}}}]}}")
    flags = _replay(amputated, telling, "lost_legs")
    assert flags[round(FAULT_S / CONTROL_PERIOD_S) :, 3].all()


def _judge_one_step(knee_velocity: float) -> bool:
    """Whether the leg-loss detector flags the front-left leg at its second step, its knee
    target having moved and its knee turning at `knee_velocity`."""
    detector = LegLossDetector()
    context = detector.CreateDefaultContext()
    observation = np.zeros(detector.get_input_port(0).size())
    observation[: ROBOT.num_joints] = ROBOT.nominal_joint_positions()
    observation[ROBOT.num_joints : 2 * ROBOT.num_joints] = 1.0  # every joint turning
    targets = ROBOT.nominal_joint_positions()
    for step, knee_target_offset in enumerate((0.0, 0.02)):
        context.SetTime(step * CONTROL_PERIOD_S)
        if step == 1:
            observation[ROBOT.num_joints + ROBOT.knee_indices[0]] = knee_velocity
            targets = targets.copy()
            targets[ROBOT.knee_indices[0]] += knee_target_offset
        detector.GetInputPort("observation").FixValue(context, observation)
        detector.GetInputPort("desired_joint_positions").FixValue(context, targets)
        flags = detector.GetOutputPort("lost_legs").Eval(context).copy()
        context.SetDiscreteState(detector.EvalUniquePeriodicDiscreteUpdate(context))
    return bool(flags[0] > 0.5)


def test_a_working_knee_caught_nearly_still_is_not_a_lost_leg():
    # Seed 7003 on flat ground: the front-left knee read 5.7e-6 rad/s at a reversal.
    assert not _judge_one_step(5.7e-6)
    assert _judge_one_step(0.0)  # a locked knee reads exactly zero


@pytest.mark.parametrize(
    "joint, offset_rad, share",
    [
        ("front_left_hip_pitch", 0.35, 0.7),
        ("rear_right_knee", -0.35, 0.7),
        ("rear_left_hip_roll", 0.35, 1.0),  # pitch and knee cannot undo a sideways swing
    ],
)
def test_a_blocked_joints_stance_brings_its_foot_back_toward_its_nominal_place(
    joint, offset_rad, share
):
    from drake_metaloco.programs.stance import _kinematics, blocked_joint_stance

    index = ROBOT.joint_index(joint)
    nominal = ROBOT.nominal_joint_positions()
    blocked = nominal.copy()
    blocked[index] += offset_rad
    stance = blocked_joint_stance(ROBOT, {index: blocked[index]})
    leg = index // ROBOT.joints_per_leg
    kinematics = _kinematics(ROBOT, None)

    def foot(pose):
        kinematics.set(pose, 1.0)
        return kinematics.feet()[leg]

    assert stance[index] == blocked[index]  # the blocked joint stays where it is
    others = np.arange(ROBOT.num_joints) // ROBOT.joints_per_leg != leg
    np.testing.assert_array_equal(stance[others], nominal[others])  # other legs nominal
    assert np.linalg.norm(foot(stance) - foot(nominal)) < share * np.linalg.norm(
        foot(blocked) - foot(nominal)
    )
