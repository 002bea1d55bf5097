"""The SpotMicro model: what loads, how heavy, its limits, and that it stands."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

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


def test_joint_limits_efforts_and_gearbox(plant):
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        joint = actuator.joint()
        kind = robot.joint_type(joint.name())
        assert joint.position_lower_limits()[0] == robot.POSITION_LOWER_LIMITS[kind]
        assert joint.position_upper_limits()[0] == robot.POSITION_UPPER_LIMITS[kind]
        assert joint.velocity_upper_limits()[0] == robot.VELOCITY_LIMIT
        assert actuator.effort_limit() == robot.EFFORT_LIMIT
        reflected = actuator.default_rotor_inertia() * actuator.default_gear_ratio() ** 2
        assert reflected == pytest.approx(1e-3)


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
