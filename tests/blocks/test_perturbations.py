"""The perturbation blocks in built scenarios: when they act, on which joint or body of
which robot, and what a saved replay shows of a lost leg."""

import base64
import re

import numpy as np
import pytest
import umsgpack
from pydrake.geometry import Meshcat, Role
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.blocks.perturbations.amputation import (
    AddAmputation,
    Amputation,
    AmputationConfig,
)
from drake_metaloco.blocks.perturbations.friction import (
    AddFrictionSchedule,
    FrictionConfig,
    friction_in_force,
)
from drake_metaloco.blocks.perturbations.motor_fault import (
    AddMotorFault,
    MotorFault,
    MotorFaultConfig,
)
from drake_metaloco.blocks.perturbations.push import AddPushes, BaseForceSchedule, PushConfig
from drake_metaloco.blocks.plant import AddSpotMicro
from drake_metaloco.blocks.schedule import ConfigError
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import load_scenario


def _perturbation(runner, kind):
    (system,) = [p for p in runner.systems.context_perturbations if isinstance(p, kind)]
    return system


def test_a_motor_fault_holds_from_its_start_until_just_before_its_end(build):
    text = "motor_faults: [{joint: rear_left_knee, start_s: 0.2, end_s: 0.6}]"
    fault = _perturbation(build("default", "stand", text=text), MotorFault)
    assert [fault.locked_at(t) for t in (0.18, 0.2, 0.58, 0.6)] == [False, True, True, False]


def test_a_joint_blocked_where_it_is_stays_there_while_commanded_elsewhere(build):
    text = "motor_faults: [{joint: front_right_knee, start_s: 0.1, end_s: 0.7}]"
    log = build("default", "random", text=text).run(duration_s=0.8, seed=4)
    knee = log.observations[:, robot_description().joint_index("front_right_knee")]
    blocked = (log.times_s >= 0.1 - 1e-9) & (log.times_s < 0.7 - 1e-9)
    assert np.ptp(knee[blocked]) < 1e-9
    assert np.ptp(knee[log.times_s >= 0.72]) > 1e-3  # free again


def test_a_lost_lower_leg_locks_the_knee_and_leaves_the_hip_free(build):
    text = "amputations: [{leg: front_right, start_s: 0.1}]"
    log = build("default", "random", text=text).run(duration_s=0.6, seed=2)
    robot = robot_description()
    after = log.times_s >= 0.1 - 1e-9
    knee = log.observations[after, robot.joint_index("front_right_knee")]
    hip = log.observations[after, robot.joint_index("front_right_hip_pitch")]
    assert np.ptp(knee) < 1e-9 and np.ptp(hip) > 1e-3


def test_a_block_made_directly_checks_its_settings(build):
    systems = build("default", "stand").systems
    plant, scene_graph = systems.plant, systems.scene_graph
    with pytest.raises(ConfigError, match="need low <= high"):
        Amputation(plant, scene_graph, "front_left", random_start_s=[2.0, 1.0])
    with pytest.raises(ConfigError, match="blocked angle of front_right_knee"):
        MotorFault(plant, "front_right_knee", angle_rad=5.0)
    with pytest.raises(ConfigError, match="end_s must be after start_s"):
        MotorFault(plant, "front_right_knee", None, start_s=1.0, end_s=0.5)


def test_on_the_a1_the_perturbations_act_on_its_own_joints_and_bodies():
    a1 = robot_description("a1")
    index = a1.joint_index("front_right_knee")
    angle = a1.joint_position_lower_limits()[index] + 0.02  # below the SpotMicro's limit
    text = (
        f"motor_faults: [{{joint: front_right_knee, angle_rad: {angle}}}]\n"
        "amputations: [{leg: rear_left, start_s: 0.1}]\n"
        "pushes: [{start_s: 0.1, duration_s: 0.1, force_N: [0.0, 20.0, 0.0]}]"
    )
    controller = make_controller("stand", robot=a1)
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("a1", text=text), controller))
    log = runner.run(duration_s=0.3, stop_on_fall=False)
    assert log.observations[:, index] == pytest.approx(angle, abs=1e-9)
    systems = runner.systems
    context = runner.simulator.get_context()
    inspector = (
        systems.scene_graph.get_query_output_port()
        .Eval(systems.scene_graph.GetMyContextFromRoot(context))
        .inspector()
    )
    push = systems.diagram.GetSubsystemByName("push")
    (applied,) = push.get_output_port().Eval(push.GetMyContextFromRoot(context))
    assert applied.body_index == systems.plant.GetBodyByName(a1.base_body).index()
    for body in a1.leg("rear_left").lower_leg_bodies:
        frame = systems.plant.GetBodyFrameIdOrThrow(systems.plant.GetBodyByName(body).index())
        assert inspector.NumGeometriesForFrameWithRole(frame, Role.kProximity) == 0, body


def _visibility_keys(meshcat: Meshcat, path_end: str) -> list[tuple[float, bool]]:
    """The (time s, visible) keys of the saved replay's track for the object at `path_end`."""
    keys = []
    for encoded in re.findall(r"base64,([A-Za-z0-9+/=]+)", meshcat.StaticHtml()):
        data = base64.b64decode(encoded)
        if b"set_animation" not in data[:32]:
            continue
        message = umsgpack.unpackb(data)
        for animation in message["animations"]:
            if animation["path"].endswith(path_end):
                for track in animation["clip"]["tracks"]:
                    if track["name"] == ".visible":
                        fps = animation["clip"]["fps"]
                        keys += [(key["time"] / fps, key["value"]) for key in track["keys"]]
    return keys


def test_a_saved_replay_shows_the_lower_leg_from_the_start_and_hides_it_at_the_loss(build):
    meshcat = Meshcat()
    text = "amputations: [{leg: rear_left, start_s: 0.1}]"
    runner = build("default", "stand", text=text, meshcat=meshcat)
    runner.run(duration_s=0.2, record=True)
    body = runner.systems.robot.leg("rear_left").lower_leg_bodies[0]
    (shown, hidden) = _visibility_keys(meshcat, f"/{body}")
    assert shown == (0.0, True)
    assert hidden[0] == pytest.approx(0.1, abs=0.02) and hidden[1] is False


def test_a_push_acts_from_its_start_until_just_before_its_end():
    pushes = BaseForceSchedule(BodyIndex(1), [PushConfig(1.0, 0.25, [0.0, 10.0, 0.0])])
    context = pushes.CreateDefaultContext()
    forces = [pushes.force_at(context, t)[1] for t in (0.99, 1.0, 1.24, 1.25)]
    assert forces == [0.0, 10.0, 10.0, 0.0]


def test_a_diagram_built_by_hand_gets_the_spotmicro_s_blocks_by_default():
    """As docs/build-your-own-diagram.md builds one: no robot named, the SpotMicro's."""
    builder = DiagramBuilder()
    plant, scene_graph, _ = AddSpotMicro(builder)
    pushes = AddPushes(builder, plant, [PushConfig()])
    fault = AddMotorFault(builder, plant, MotorFaultConfig(joint="front_right_knee"))
    amputation = AddAmputation(builder, plant, scene_graph, AmputationConfig(leg="rear_left"))
    friction = AddFrictionSchedule(builder, plant, scene_graph, FrictionConfig())
    builder.Build()
    assert pushes.get_output_port().get_name() == "applied_spatial_force"
    assert amputation.get_output_port().get_name() == "amputated"
    assert [system.get_name() for system in (pushes, fault, amputation, friction)] == [
        "push",
        "motor_fault_front_right_knee",
        "amputation_rear_left",
        "friction",
    ]
    # Made directly, too.
    Amputation(plant, scene_graph, "front_left")
    MotorFault(plant, "front_left_knee", None)


@pytest.mark.parametrize("leg", ["front_left", "rear_right"])
def test_after_a_lost_leg_every_remaining_contact_gets_the_scheduled_friction(build, leg):
    text = (
        f"amputations: [{{leg: {leg}, start_s: 0.0}}]\n"
        "friction: {times_s: [0.0, 0.04], values: [0.8, 0.3]}"  # changes after the loss
    )
    runner = build("default", "stand", text=text)
    seen = {}

    def record(step, root_context):
        seen[step] = friction_in_force(runner.systems.scene_graph, root_context)

    runner.run(duration_s=0.06, step_callback=record)
    assert seen[2] == pytest.approx([0.3] * len(seen[2]))
