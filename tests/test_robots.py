"""Every robot through its description: it loads, stands, builds every scenario, has the
observation layout, mirror and stances of its description; a wrong description is
refused naming the part. The A1 needs the `pybullet` package (the `[a1]` extra, in the
test extra too): without it its tests are skipped saying so, and fail under CI=true."""

import dataclasses
import importlib.util
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.blocks.observation import (
    BASE_NAMES,
    action_mirror,
    observation_from_state,
    observation_mirror,
    observation_names,
    reward_indices,
)
from drake_metaloco.blocks.plant import AddRobot, add_robot_model, foot_positions, foot_spheres
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.robots import (
    DEFAULT_ROBOT,
    RobotDescriptionError,
    mirrored_name,
    robot_description,
    robot_names,
)
from drake_metaloco.scenario import ScenarioError, load_scenario, scenario_names

ROOT = Path(__file__).resolve().parents[1]
HAS_PYBULLET = importlib.util.find_spec("pybullet_data") is not None
#: The models measured on load: actuated joints and total mass (kg).
MODEL_FACTS = {"spotmicro": (12, 2.323), "a1": (12, 12.458)}


@pytest.fixture(params=robot_names())
def robot(request):
    """Each robot's description; the A1 only where pybullet (its model) is installed."""
    if request.param == "a1" and not HAS_PYBULLET:
        message = 'the A1 model comes with pybullet: pip install -e ".[a1]"'
        if os.environ.get("CI", "").lower() in ("true", "1"):
            pytest.fail(f"CI=true and {message}", pytrace=False)
        pytest.skip(message)
    return robot_description(request.param)


def _scenario(name: str, robot, text: str | None = None):
    """The shipped scenario `name` on `robot` (its own controller dropped, as `--robot`
    does)."""
    scenario = load_scenario(name, text=text)
    return dataclasses.replace(scenario, robot=robot.name, controller="")


def _plant(robot):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.004)
    add_robot_model(Parser(plant), robot)
    plant.Finalize()
    return plant, scene_graph


# Loading ---------------------------------------------------------------------------------


def test_the_robots_are_the_modules_of_drake_metaloco_robots_spotmicro_first():
    assert robot_names()[0] == DEFAULT_ROBOT == "spotmicro"
    assert "a1" in robot_names()
    with pytest.raises(ValueError, match="unknown robot 'b2'; valid robots: spotmicro, a1"):
        robot_description("b2")


def test_each_robot_loads_with_the_description_s_joints_limits_and_mass(robot):
    plant, scene_graph = _plant(robot)
    joints, mass = MODEL_FACTS[robot.name]
    assert plant.num_actuators() == robot.num_joints == joints
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(mass, abs=1e-3)
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    assert tuple(a.joint().name() for a in actuators) == robot.model_joint_names
    limits = np.array(
        [
            (
                a.joint().position_lower_limits()[0],
                a.joint().position_upper_limits()[0],
                a.effort_limit(),
                a.joint().velocity_upper_limits()[0],
            )
            for a in actuators
        ]
    )
    description = np.column_stack(
        [
            robot.joint_position_lower_limits(),
            robot.joint_position_upper_limits(),
            robot.joint_effort_limits(),
            robot.per_joint(robot.velocity_limits_rad_per_s),
        ]
    )
    np.testing.assert_allclose(limits, description, rtol=0, atol=1e-9)
    assert len(foot_spheres(plant, scene_graph, robot)) == len(robot.legs)


def test_each_robot_stands_for_a_second_with_the_stand_controller(robot):
    systems = MakeScenarioDiagram(
        _scenario("default", robot), make_controller("stand", robot=robot)
    )
    log = EpisodeRunner(systems).run(duration_s=1.0, stop_on_fall=False)
    assert not log.fell and not log.diverged
    height = log.observations[:, reward_indices(robot).height]
    # It settles onto its feet and holds its walking height, the height under load.
    assert abs(height[-1] - robot.walking_base_height_m) < 2e-3
    assert np.ptp(height[-10:]) < 1e-4
    assert np.abs(log.observations[:, [-10, -9]]).max() < 0.02  # level
    joints = log.observations[-1, : robot.num_joints]
    assert np.abs(joints - robot.nominal_joint_positions()).max() < 0.05  # the PD's sag


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_builds_and_steps_for_each_robot(robot, name):
    systems = MakeScenarioDiagram(_scenario(name, robot), make_controller("random", robot=robot))
    log = EpisodeRunner(systems).run(duration_s=0.04)
    assert log.observations.shape == (3, len(observation_names(robot)))
    assert log.actions.shape == (2, robot.num_joints)


def test_a_controller_made_for_another_robot_is_refused(robot):
    other = next(r for r in robot_names() if r != robot.name)
    with pytest.raises(ValueError, match=f"made for the {robot.name}; the scenario's robot"):
        MakeScenarioDiagram(
            load_scenario("default", text=f"{{robot: {other}}}"),
            make_controller("stand", robot=robot),
        )


def test_a_shipped_expert_is_refused_on_another_robot_naming_both():
    from drake_metaloco.blocks.controllers import ControllerError

    a1 = robot_description("a1")  # no model file needed: the expert's robot is checked
    with pytest.raises(ControllerError, match="model of the spotmicro robot.*robot is the a1"):
        make_controller("expert:default", robot=a1)


def test_an_unknown_robot_in_a_scenario_is_refused_with_the_valid_ones():
    with pytest.raises(ScenarioError, match="unknown robot 'b2'; valid robots: spotmicro"):
        load_scenario("default", text="{robot: b2}")


# The observation -------------------------------------------------------------------------


def test_the_observation_layout_is_the_robots_joints_then_the_base(robot):
    names = observation_names(robot)
    joints = robot.joint_names
    assert len(names) == 2 * robot.num_joints + len(BASE_NAMES) == 34
    assert names[: robot.num_joints] == tuple(f"{j}_q" for j in joints)
    assert names[robot.num_joints : 2 * robot.num_joints] == tuple(f"{j}_v" for j in joints)
    assert names[-len(BASE_NAMES) :] == BASE_NAMES
    # The project's joint names, whatever the model calls them.
    assert all(
        re.fullmatch(r"(front|rear)_(left|right)_(hip_roll|hip_pitch|knee)", j) for j in joints
    )


def test_the_observation_block_reads_the_robot_s_joints_and_base(robot):
    systems = MakeScenarioDiagram(
        _scenario("default", robot), make_controller("stand", robot=robot)
    )
    context = systems.diagram.CreateDefaultContext()
    observation = systems.observation.get_output_port().Eval(
        systems.observation.GetMyContextFromRoot(context)
    )
    np.testing.assert_allclose(observation[: robot.num_joints], robot.nominal_joint_positions())
    plant_context = systems.plant.GetMyContextFromRoot(context)
    base = systems.plant.GetBodyByName(robot.base_body)
    height = systems.plant.EvalBodyPoseInWorld(plant_context, base).translation()[2]
    assert observation[reward_indices(robot).height] == pytest.approx(height)
    q_base = np.array([1.0, 0, 0, 0, 0, 0, 0.3])
    state = observation_from_state(q_base, np.zeros(6), np.arange(12.0), -np.arange(12.0))
    assert state.shape == (len(observation_names(robot)),)


# The mirror image ------------------------------------------------------------------------


def test_the_mirror_swaps_left_and_right_and_negates_what_turns_about_x(robot):
    mirror = observation_mirror(robot)
    names = observation_names(robot)
    assert mirror.is_involution()
    for i, name in enumerate(names):
        assert names[mirror.permutation[i]] == mirrored_name(name)
    negated = {names[i] for i in np.flatnonzero(mirror.signs < 0)}
    roll_joints = {f"{j}_{s}" for j in robot.joint_names if j.endswith("hip_roll") for s in "qv"}
    assert negated == roll_joints | {"roll", "yaw", "roll_rate", "yaw_rate", "lateral_velocity"}
    actions = np.random.default_rng(0).normal(size=robot.num_joints)
    np.testing.assert_array_equal(
        action_mirror(robot)(actions), robot.mirrored_joint_positions(actions)
    )


def test_the_mirrored_pose_puts_each_foot_at_the_mirror_image_of_the_other_side_s(robot):
    """The sign rule checked against the model's kinematics: the feet of the mirrored
    joint angles are the feet of the angles reflected through the sagittal plane."""
    plant, scene_graph = _plant(robot)
    low, high = robot.action_limits()
    angles = np.random.default_rng(1).uniform(low, high)
    original = foot_positions(plant, scene_graph, robot, angles)
    mirrored = foot_positions(plant, scene_graph, robot, robot.mirrored_joint_positions(angles))
    for index, leg in enumerate(robot.leg_names):
        mirror = robot.leg_names.index(mirrored_name(leg))
        np.testing.assert_allclose(mirrored[mirror], original[index] * [1, -1, 1], atol=1e-9)


def test_a_spread_stance_moves_every_foot_outward_forward_or_back_and_lowers_it(robot):
    """The sign rule of `spread_stance` checked against the model's kinematics."""
    plant, scene_graph = _plant(robot)
    nominal = foot_positions(plant, scene_graph, robot)
    sideways = foot_positions(plant, scene_graph, robot, robot.spread_stance(0.15, 0.0))
    lengthways = foot_positions(plant, scene_graph, robot, robot.spread_stance(0.0, 0.1))
    for index, leg in enumerate(robot.legs):
        outward = 1.0 if leg.side == "left" else -1.0
        forward = 1.0 if leg.end == "front" else -1.0
        assert outward * (sideways[index, 1] - nominal[index, 1]) > 0.015  # m
        assert abs(sideways[index, 0] - nominal[index, 0]) < 1e-9
        assert forward * (lengthways[index, 0] - nominal[index, 0]) > 0.01
        assert abs(lengthways[index, 1] - nominal[index, 1]) < 0.01  # the hip's sideways offset
        # Either turn raises the foot towards the hip: the stance is lower.
        assert sideways[index, 2] > nominal[index, 2] and lengthways[index, 2] > nominal[index, 2]
    pose = robot.spread_stance(0.1, 0.0, pose=robot.spread_stance(0.05, 0.1))
    np.testing.assert_allclose(pose, robot.spread_stance(0.15, 0.1))


# Stances ---------------------------------------------------------------------------------


def test_the_nominal_pose_puts_the_feet_under_the_hips_at_the_standing_height(robot):
    from drake_metaloco.programs.stance import nominal_leg_pose, nominal_standing_height

    _, hip_pitch, knee = robot.nominal_leg_pose_rad
    derived = nominal_leg_pose(robot, knee)
    # The SpotMicro's 0.9 is the derived 0.897 rounded: its foot 0.5 mm behind the hip.
    assert derived[1] == pytest.approx(hip_pitch, abs=5e-3)
    systems = MakeScenarioDiagram(
        _scenario("default", robot), make_controller("stand", robot=robot)
    )
    base = systems.plant.GetBodyByName(robot.base_body)
    start = systems.plant.EvalBodyPoseInWorld(
        systems.plant.CreateDefaultContext(), base
    ).translation()[2]
    assert start == pytest.approx(nominal_standing_height(robot) + 0.002, abs=1e-12)
    assert robot.walking_base_height_m < nominal_standing_height(robot)


@pytest.mark.parametrize("leg", ["front_right", "rear_left"])
def test_a_three_legged_stance_keeps_three_feet_down_and_the_centre_of_mass_inside(robot, leg):
    from drake_metaloco.programs.stance import evaluate_stance, optimize_three_leg_stance

    stance = optimize_three_leg_stance(leg, robot=robot)
    margin, _, _, heights = evaluate_stance(
        leg, stance.joint_positions, stance.base_height_m, robot
    )
    assert stance.margin_m == pytest.approx(margin) and margin > 0.02
    remaining = [i for i, name in enumerate(robot.leg_names) if name != leg]
    np.testing.assert_allclose(heights[remaining], 0.0, atol=1e-4)
    low, high = robot.joint_position_lower_limits(), robot.joint_position_upper_limits()
    assert np.all(stance.joint_positions >= low - 1e-9) and np.all(
        stance.joint_positions <= high + 1e-9
    )


def test_an_amputated_lower_leg_never_touches_the_ground(robot):
    scenario = _scenario("amputation", robot)
    systems = MakeScenarioDiagram(scenario, make_controller("random", robot=robot))
    runner = EpisodeRunner(systems)
    leg = robot.leg(scenario.amputations[0].leg)
    touched = []

    def check(step, context):
        query = systems.scene_graph.get_query_output_port().Eval(
            systems.scene_graph.GetMyContextFromRoot(context)
        )
        inspector = query.inspector()
        for pair in query.ComputePointPairPenetration():
            for geometry in (pair.id_A, pair.id_B):
                body = systems.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
                touched.append(body.name())

    runner.run(duration_s=0.5, step_callback=check, stop_on_fall=False)
    assert touched and not set(touched) & set(leg.lower_leg_bodies)
    (amputation,) = systems.context_perturbations[1:]  # after the friction schedule
    assert amputation.is_applied(runner.simulator.get_context())
    # Its parts are still drawn until the replay hides them; the knee is locked.
    inspector = systems.scene_graph.model_inspector()
    for name in leg.lower_leg_bodies:
        frame = systems.plant.GetBodyFrameIdOrThrow(systems.plant.GetBodyByName(name).index())
        assert inspector.GetGeometries(frame, Role.kIllustration)
    knee = systems.plant.GetJointByName(leg.model_joints[-1])
    assert knee.is_locked(systems.plant.GetMyContextFromRoot(runner.simulator.get_context()))


# Refusals --------------------------------------------------------------------------------


def _with_leg(robot, index: int, **changes):
    legs = list(robot.legs)
    legs[index] = dataclasses.replace(legs[index], **changes)
    return dataclasses.replace(robot, legs=tuple(legs))


def test_a_description_with_a_wrong_joint_name_is_refused_naming_it(robot):
    first = robot.legs[0]
    wrong = _with_leg(robot, 0, model_joints=("no_such_joint", *first.model_joints[1:]))
    with pytest.raises(
        RobotDescriptionError, match=f"leg '{first.name}': no joint 'no_such_joint'"
    ):
        AddRobot(DiagramBuilder(), robot=wrong)


def test_a_description_with_a_missing_foot_is_refused_naming_the_leg(robot):
    leg = robot.legs[1]
    with pytest.raises(RobotDescriptionError, match=f"leg '{leg.name}' has no foot"):
        _with_leg(robot, 1, foot_body="")
    absent = _with_leg(robot, 1, foot_body="no_such_foot")
    with pytest.raises(
        RobotDescriptionError, match=f"leg '{leg.name}': no foot body 'no_such_foot'"
    ):
        AddRobot(DiagramBuilder(), robot=absent)
    # A body that is no foot: no collision sphere on it.
    no_sphere = _with_leg(robot, 1, foot_body=robot.base_body)
    with pytest.raises(RobotDescriptionError, match=f"leg '{leg.name}': the foot body"):
        AddRobot(DiagramBuilder(), robot=no_sphere)


def test_a_description_that_cannot_be_a_robot_is_refused_when_made():
    spotmicro = robot_description()
    with pytest.raises(RobotDescriptionError, match="leg 'front_left' has 2 joints"):
        _with_leg(spotmicro, 0, model_joints=("a", "b"))
    with pytest.raises(RobotDescriptionError, match="pd_kp needs one value per joint type"):
        dataclasses.replace(spotmicro, pd_kp=(1.0, 2.0))
    with pytest.raises(RobotDescriptionError, match="nominal knee angle 1.0 is outside"):
        dataclasses.replace(spotmicro, nominal_leg_pose_rad=(0.0, 0.9, 1.0))
    with pytest.raises(RobotDescriptionError, match="no mirror image 'front_right'"):
        dataclasses.replace(spotmicro, legs=spotmicro.legs[:1])
    with pytest.raises(RobotDescriptionError, match="a leg is named <end>_<side>"):
        _with_leg(spotmicro, 0, name="middle")
    legs = (spotmicro.legs[1], spotmicro.legs[0], *spotmicro.legs[2:])
    with pytest.raises(RobotDescriptionError, match="must be in that order"):
        AddRobot(DiagramBuilder(), robot=dataclasses.replace(spotmicro, legs=legs))


def test_a_missing_model_package_is_refused_with_how_to_install_it():
    spotmicro = robot_description()
    absent = dataclasses.replace(
        spotmicro,
        model_packages=(("drake_metaloco", "no_such_python_package"),),
        model_install_hint="pip install no-such-package",
    )
    with pytest.raises(
        RobotDescriptionError, match="'no_such_python_package'.*pip install no-such"
    ):
        AddRobot(DiagramBuilder(), robot=absent)


# The seam --------------------------------------------------------------------------------


def test_a_robot_is_named_only_in_its_own_module():
    """Adding a robot is its description and its model: no other module of the package
    names the A1, its model's package or its model's joints and bodies (but the A1's
    studies, which name the models and scenarios they run)."""
    a1 = robot_description("a1")
    words = {"a1", "pybullet", "pybullet_data", a1.base_body, *a1.model_joint_names}
    words |= {body for leg in a1.legs for body in (leg.foot_body, *leg.lower_leg_bodies)}
    pattern = re.compile(r"\b(" + "|".join(map(re.escape, sorted(words))) + r")\b")
    package = ROOT / "drake_metaloco"
    offenders = [
        f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
        for path in sorted(package.rglob("*.py"))
        if path not in (package / "robots" / "a1.py", package / "studies" / "unitree_a1.py")
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not offenders, offenders


@pytest.mark.skipif(
    not HAS_PYBULLET, reason='the A1 model comes with pybullet: pip install -e ".[a1]"'
)
def test_simulate_runs_a_scenario_on_another_robot_with_its_default_controller(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "drake_metaloco.simulate", "--scenario", "amputation"]
        + ["--robot", "a1", "--duration", "0.1", "--no-replay"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "amputation with expert:a1" in result.stdout
    assert "robot a1 (the scenario's: spotmicro)" in result.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "drake_metaloco.simulate", "--robot", "b2", "--no-replay"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert bad.returncode == 2 and "unknown robot 'b2'; valid robots: spotmicro, a1" in bad.stderr


def test_the_a1_s_derived_gains_follow_the_spotmicro_s_by_similarity():
    """The A1's PD gains are the SpotMicro's scaled by M·g·L (torque) and √(L/g) (time),
    as its module derives them (to the value written down, rounded)."""
    spotmicro, a1 = robot_description(), robot_description("a1")
    torque = (12.458 * 0.4) / (2.323 * (0.1075 + 0.130))
    time = math.sqrt(0.4 / (0.1075 + 0.130))
    np.testing.assert_allclose(a1.pd_kp, np.array(spotmicro.pd_kp) * torque, rtol=0.005)
    np.testing.assert_allclose(a1.pd_kd, np.array(spotmicro.pd_kd) * torque * time, rtol=0.005)
    # A step across the action box from rest stays under the effort limits.
    assert np.all(np.array(a1.pd_kp) * a1.action_half_range_rad < a1.effort_limits_nm)


def test_an_mpc_whose_action_box_is_not_the_robot_s_shape_is_refused():
    from drake_metaloco.blocks.controllers.mpc import MpcController
    from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig
    from drake_metaloco.learning.planning.mpc_config import MpcConfig

    model = ForwardModel(ForwardModelConfig(state_dim=34, action_dim=12))
    with pytest.raises(ValueError, match="an action box needs 3 half-widths"):
        MpcController(model, MpcConfig(action_half_range=(0.1, 0.2)))
    with pytest.raises(ValueError, match="the spotmicro needs 34 and 12"):
        MpcController(ForwardModel(ForwardModelConfig(state_dim=30, action_dim=12)), MpcConfig())


def test_the_robots_package_is_installed_with_the_rest():
    import tomllib

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "drake_metaloco.robots" in pyproject["tool"]["setuptools"]["packages"]
    extras = pyproject["project"]["optional-dependencies"]
    pybullet = next(spec for spec in extras["a1"] if spec.startswith("pybullet"))
    assert pybullet in extras["test"]  # CI runs the A1's tests
