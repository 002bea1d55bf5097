"""Three legs: the optimised stance, the mirror image of the robot, amputating any leg."""

import numpy as np
import pytest

from drake_metaloco import robot
from drake_metaloco.blocks.controllers.base import JointTargetController
from drake_metaloco.blocks.observation import OBSERVATION_NAMES, action_mirror, observation_mirror
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.programs.stance import evaluate_stance, optimize_three_leg_stance
from drake_metaloco.scenario import is_own_mirror_image, load_scenario, mirror_scenario


class _Playback(JointTargetController):
    """Plays a fixed sequence of joint targets, one per 50 Hz step."""

    def __init__(self, actions: np.ndarray) -> None:
        super().__init__()
        self._actions = actions

    def NextAction(self, context, history, state):
        return self._actions[min(self.step_index(context), len(self._actions) - 1)]


def _wobble(steps: int) -> np.ndarray:
    t = np.arange(steps) * 0.02
    actions = np.tile(robot.nominal_joint_positions(), (steps, 1))
    for leg, phase in enumerate((0.0, 1.3, 2.1, 0.4)):
        actions[:, 3 * leg] += 0.05 * np.sin(6 * t + phase)
        actions[:, 3 * leg + 1] += 0.15 * np.sin(8 * t + phase)
        actions[:, 3 * leg + 2] += 0.15 * np.sin(8 * t + phase + 0.8)
    return actions


@pytest.mark.parametrize("leg", ["front_right", "rear_left"])
def test_stance_puts_the_centre_of_mass_inside_the_three_feet_by_its_margin(leg):
    stance = optimize_three_leg_stance(leg)
    # Checked with a plant of its own: the centre of mass without that lower leg.
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(robot.package_xml_path()))
    parser.AddModels(url=robot.MODEL_URL)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetFreeBodyPose(
        context, plant.GetBodyByName("base"), RigidTransform([0, 0, stance.base_height_m])
    )
    for name, angle in zip(robot.JOINT_NAMES, stance.joint_positions, strict=True):
        plant.GetJointByName(name).set_angle(context, angle)
    masses, points = [], []
    parts = ("shoulder", "upper_leg", "lower_leg")
    for name in ("base", *(f"{other}_{part}" for other in robot.LEG_NAMES for part in parts)):
        if name == f"{leg}_lower_leg":
            continue
        body = plant.GetBodyByName(name)
        masses.append(body.default_mass())
        points.append(plant.EvalBodyPoseInWorld(context, body) @ body.default_com())
    com = np.average(points, axis=0, weights=masses)[:2]
    feet = []
    for other in robot.LEG_NAMES:
        if other == leg:
            continue
        foot = plant.CalcPointsPositions(
            context,
            plant.GetBodyByName(f"{other}_lower_leg").body_frame(),
            [0, 0, -robot.LOWER_LEG_LENGTH],
            plant.world_frame(),
        ).ravel()
        assert foot[2] == pytest.approx(robot.FOOT_RADIUS, abs=1e-4)  # on the ground
        feet.append(foot[:2])
    feet = np.array(feet)
    # Distance to each edge of the triangle, positive inside.
    centroid = feet.mean(axis=0)
    distances = []
    for i in range(3):
        a, b = feet[i], feet[(i + 1) % 3]
        normal = np.array([b[1] - a[1], a[0] - b[0]]) / np.linalg.norm(b - a)
        normal *= np.sign(np.dot(centroid - a, normal))
        distances.append(np.dot(com - a, normal))
    assert min(distances) == pytest.approx(stance.margin_m, abs=2e-4)
    assert stance.margin_m > 0.04  # at the nominal pose: 15 mm (front) or -10 mm (rear)
    nominal_margin, *_ = evaluate_stance(leg, robot.nominal_joint_positions(), 0.178)
    assert stance.margin_m > nominal_margin + 0.03


def test_the_stance_command_prints_a_stance_the_robot_stands_in_on_three_legs(capsys):
    import re

    from drake_metaloco.blocks.controllers.simple import StandController
    from drake_metaloco.programs.stance import DEFAULT_BASE_HEIGHT_M, main

    assert main(["--leg", "rear_left"]) == 0
    margins, positions = capsys.readouterr().out.splitlines()
    nominal_mm, stance_mm = map(float, re.findall(r"([-+][0-9.]+) mm", margins))
    assert margins.startswith("missing rear_left:")
    assert nominal_mm < 0 and stance_mm > 40  # outside the three feet, then well inside
    printed = np.array([float(v) for v in positions.removeprefix("joint positions:").split()])
    assert printed.shape == (12,)
    # The printed margin is that of the printed pose, without the named leg.
    margin_m, *_ = evaluate_stance("rear_left", printed, DEFAULT_BASE_HEIGHT_M)
    assert margin_m * 1e3 == pytest.approx(stance_mm, abs=0.2)
    # What a user copies into a recipe: the robot without that lower leg stands in it,
    # where at the nominal pose it falls.
    scenario = load_scenario("default", text="amputations: [{leg: rear_left, start_s: 0.0}]")

    def stand(pose=None):
        controller = StandController(nominal_joint_positions=pose)
        return EpisodeRunner(MakeScenarioDiagram(scenario, controller)).run(duration_s=1.5)

    assert stand().fell
    standing = stand(printed)
    assert not standing.fell and standing.observations[-1, 33] > 0.12


def test_the_mirror_of_a_stance_is_the_stance_of_the_mirrored_leg():
    front_right = optimize_three_leg_stance("front_right")
    front_left = optimize_three_leg_stance("front_left")
    np.testing.assert_allclose(
        robot.mirrored_joint_positions(front_right.joint_positions),
        front_left.joint_positions,
        atol=1e-3,
    )


def test_observation_mirror_maps_every_named_entry():
    mirror = observation_mirror()
    assert mirror.is_involution()
    for i, name in enumerate(OBSERVATION_NAMES):
        source = OBSERVATION_NAMES[mirror.permutation[i]]
        assert source == robot.mirrored_name(name)
        negated = name in ("roll", "yaw", "roll_rate", "yaw_rate", "lateral_velocity") or (
            "hip_roll" in name
        )
        assert mirror.signs[i] == (-1.0 if negated else 1.0), name
    assert action_mirror().is_involution()


def test_mirror_scenario():
    lateral = mirror_scenario(load_scenario("lateral_force"))
    assert lateral.pushes[0].force_N == [0.0, -3.5, 0.0]
    assert mirror_scenario(load_scenario("amputation")).amputations[0].leg == "front_left"
    assert is_own_mirror_image(load_scenario("default"))
    assert not is_own_mirror_image(load_scenario("damaged_motor"))


def test_a_mirrored_episode_of_the_plant_is_the_episode_of_the_mirrored_scenario():
    actions = _wobble(50)
    scenario = load_scenario(
        "default",
        text="{pushes: [{start_s: 0.2, duration_s: 0.3, force_N: [0.0, 6.0, 0.0]}], "
        "motor_faults: [{joint: front_right_hip_roll, angle_rad: 0.2, start_s: 0.3}], "
        "amputations: [{leg: rear_left, start_s: 0.6}]}",
    )
    log = EpisodeRunner(MakeScenarioDiagram(scenario, _Playback(actions))).run(
        duration_s=1.0, stop_on_fall=False
    )
    mirrored = EpisodeRunner(
        MakeScenarioDiagram(mirror_scenario(scenario), _Playback(action_mirror()(actions)))
    ).run(duration_s=1.0, stop_on_fall=False)
    assert np.abs(log.observations[:, OBSERVATION_NAMES.index("lateral_velocity")]).max() > 0.05
    np.testing.assert_allclose(
        observation_mirror()(log.observations), mirrored.observations, atol=1e-6
    )


@pytest.mark.parametrize("leg,start_s", [("rear_right", 0.0), ("front_left", 0.4)])
def test_an_amputated_lower_leg_never_touches_the_ground_after_its_start(leg, start_s):
    scenario = load_scenario(
        "default", text=f"{{amputations: [{{leg: {leg}, start_s: {start_s}}}]}}"
    )
    # The wobble keeps every foot stepping, so the lower leg would touch if it could.
    systems = MakeScenarioDiagram(scenario, _Playback(_wobble(50)))
    plant = systems.plant
    lower_leg = plant.GetBodyByName(robot.lower_leg_body_name(leg)).index()
    touching: list[tuple[float, bool]] = []

    def check(step, root_context):
        results = plant.get_contact_results_output_port().Eval(
            plant.GetMyContextFromRoot(root_context)
        )
        bodies = set()
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            bodies |= {info.bodyA_index(), info.bodyB_index()}
        touching.append((root_context.get_time(), lower_leg in bodies))

    EpisodeRunner(systems).run(duration_s=1.0, stop_on_fall=False, step_callback=check)
    # The results at a boundary are those of the plant step that ended there.
    assert not any(touches for time, touches in touching if time > start_s)
    if start_s > 0:
        assert any(touches for time, touches in touching if time < start_s)


def test_an_expert_told_of_the_loss_plans_in_the_stance_box_from_the_loss_on():
    from drake_metaloco.blocks.controllers.mpc import MpcController
    from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig
    from drake_metaloco.programs.train_recipe import default_mpc_config
    from drake_metaloco.scenario import AmputationConfig

    stance = tuple(float(v) for v in optimize_three_leg_stance("front_right").joint_positions)
    config = default_mpc_config("cem", stance_after_loss=stance)
    config.planner_options = {"population": 8, "iterations": 1, "horizon": 2}
    model = ForwardModel(ForwardModelConfig(state_dim=34, action_dim=robot.NUM_JOINTS))
    model.set_normalization(
        (np.zeros((2, 34)), np.zeros((2, 12)), np.ones((2, 34))), overwrite=True
    )
    scenario = load_scenario("default")
    scenario.amputations = [AmputationConfig(leg="front_right", start_s=0.3)]
    log = EpisodeRunner(MakeScenarioDiagram(scenario, MpcController(model, config))).run(
        duration_s=0.6, stop_on_fall=False
    )
    nominal_box = robot.action_limits(None, None)
    stance_box = robot.action_limits(None, stance)
    times = log.times_s[: len(log.actions)]
    before, after = log.actions[times < 0.29], log.actions[times > 0.45]

    def inside(actions, box):
        return bool(np.all(actions >= box[0] - 1e-6) and np.all(actions <= box[1] + 1e-6))

    assert inside(before, nominal_box) and not inside(before, stance_box)
    assert inside(after, stance_box)
