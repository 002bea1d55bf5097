"""The SpotMicro model: what loads, how heavy, its limits, and that it stands."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator

from drake_metaloco import robot
from drake_metaloco.models.make_spotmicro_sdf import spotmicro_sdf


@pytest.fixture(scope="module")
def plant():
    plant = MultibodyPlant(0.004)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(robot.package_xml_path()))
    parser.AddModels(url=robot.MODEL_URL)
    plant.Finalize()
    return plant


def test_shipped_sdf_is_the_generated_one():
    assert (robot.models_directory() / "spotmicro.sdf").read_text() == spotmicro_sdf()


def test_twelve_actuated_joints_in_robot_order(plant):
    names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()]
    assert tuple(names) == robot.JOINT_NAMES
    assert plant.num_actuators() == 12


def test_total_mass_is_the_real_robots(plant):
    context = plant.CreateDefaultContext()
    mass = plant.CalcTotalMass(context)
    assert mass == pytest.approx(2.323, abs=0.01)


@pytest.fixture(scope="module")
def hung_plant():
    """The robot with its base welded 1 m above the world: the legs swing freely."""
    plant = MultibodyPlant(0.004)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(robot.package_xml_path()))
    parser.AddModels(url=robot.MODEL_URL)
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName(robot.BASE_BODY_NAME), RigidTransform([0, 0, 1])
    )
    plant.Finalize()
    return plant


def _driven(plant, torque_nm: float, duration_s: float, start=None) -> tuple:
    """Joint positions and velocities (robot.JOINT_NAMES order) after `duration_s` of
    `torque_nm` on every joint, from `start` (default: all joints at 0)."""
    simulator = Simulator(plant)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    joints = [plant.GetJointByName(name) for name in robot.JOINT_NAMES]
    for joint, angle in zip(joints, start if start is not None else np.zeros(12), strict=True):
        joint.set_angle(context, angle)
    plant.get_actuation_input_port().FixValue(context, np.full(12, torque_nm))
    simulator.AdvanceTo(duration_s)
    return (
        np.array([joint.get_angle(context) for joint in joints]),
        np.array([joint.get_angular_rate(context) for joint in joints]),
    )


# The real robot's joint limits (models/README.md: the SpotMicro_team URDF), in rad.
REAL_LIMITS = {"hip_roll": (-0.548, 0.548), "hip_pitch": (-2.666, 1.548), "knee": (-2.59, 0.1)}


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_joint_driven_at_full_effort_stops_at_the_real_robots_limit(hung_plant, sign):
    positions, velocities = _driven(hung_plant, sign * 3.0, 1.5)
    for name, position in zip(robot.JOINT_NAMES, positions, strict=True):
        low, high = REAL_LIMITS[robot.joint_type(name)]
        assert position == pytest.approx(high if sign > 0 else low, abs=1e-3), name
    assert np.abs(velocities).max() < 1e-6  # held there, not bouncing


def test_no_joint_gets_more_than_3_nm_nor_accelerates_faster_than_the_gearbox_allows(
    hung_plant,
):
    # models/README.md: a 3 N·m servo behind a gearbox whose reflected inertia is
    # 1e-3 kg·m² accelerates a joint at no more than 3000 rad/s²; without that inertia a
    # knee would reach about 16 000. Asked for 10 N·m, the servo still gives 3.
    dt = 0.004
    nominal = robot.nominal_joint_positions()
    _, at_limit = _driven(hung_plant, 3.0, dt, start=nominal)
    _, asked_more = _driven(hung_plant, 10.0, dt, start=nominal)
    np.testing.assert_allclose(asked_more, at_limit, rtol=1e-9)
    acceleration = at_limit / dt
    assert np.all(acceleration < 3.0 / 1e-3)
    assert np.all(acceleration > 500.0)  # every joint moves


def test_action_box_is_inside_the_joint_limits():
    assert np.all(robot.action_lower_limits() >= robot.joint_position_lower_limits())
    assert np.all(robot.action_upper_limits() <= robot.joint_position_upper_limits())


def test_stands_at_the_nominal_pose_for_two_seconds(build):
    runner = build("default", "stand")
    log = runner.run(duration_s=2.0)
    assert not log.fell
    height = log.observations[:, 33]
    assert height[-1] == pytest.approx(0.18, abs=0.015)
    assert np.ptp(height[-25:]) < 1e-3  # still, not bouncing
    joint_error = log.observations[-1, :12] - robot.nominal_joint_positions()
    assert np.max(np.abs(joint_error)) < 0.05
