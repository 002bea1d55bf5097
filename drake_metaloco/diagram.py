"""One factory that turns a scenario and a controller into a named diagram.

command ──► controller ──► joint PD (250 Hz) ──► plant ──► observation ──┐
                ▲                                  ▲                    │
                └────────────── observation ───────┼────────────────────┘
                                 pushes, friction, motor faults, amputation
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Rgba, SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, System
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from drake_metaloco.blocks.command import AddVelocityCommand, VelocityCommandSource
from drake_metaloco.blocks.joint_pd import JointPdController
from drake_metaloco.blocks.observation import ObservationSystem
from drake_metaloco.blocks.perturbations import ContextPerturbation
from drake_metaloco.blocks.perturbations.amputation import AddAmputation
from drake_metaloco.blocks.perturbations.friction import AddFrictionSchedule
from drake_metaloco.blocks.perturbations.motor_fault import AddMotorFault
from drake_metaloco.blocks.perturbations.push import AddPushes
from drake_metaloco.blocks.plant import AddRobot, joint_state_selector
from drake_metaloco.robots import RobotDescription, robot_description
from drake_metaloco.scenario import Scenario

REPLAY_FRAMES_PER_SECOND = 32.0


@dataclasses.dataclass
class ScenarioDiagram:
    """A built scenario: the diagram and handles on the systems the stepping loop needs."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    robot: RobotDescription
    observation: ObservationSystem
    controller: System
    command: VelocityCommandSource
    context_perturbations: list[ContextPerturbation]
    visualizer: MeshcatVisualizer | None = None
    meshcat: Meshcat | None = None

    def SetSeed(self, root_context: Context, seed: int) -> None:
        """Seeds every system that draws random numbers (controller, command)."""
        for system in _all_systems(self.diagram):
            if hasattr(system, "SetSeed"):
                system.SetSeed(system.GetMyMutableContextFromRoot(root_context), seed)

    def ApplyContextPerturbations(self, root_context: Context) -> None:
        for perturbation in self.context_perturbations:
            perturbation.ApplyToContext(root_context)


def _all_systems(diagram: Diagram) -> list[System]:
    systems = []
    for system in diagram.GetSystems():
        systems.append(system)
        if isinstance(system, Diagram):
            systems.extend(_all_systems(system))
    return systems


def MakeScenarioDiagram(
    scenario: Scenario,
    controller: System,
    *,
    meshcat: Meshcat | None = None,
    name: str = "scenario",
) -> ScenarioDiagram:
    """Builds the diagram of `scenario` around `controller` (`drake_metaloco.blocks.controllers`).

    The robot is the scenario's (`scenario.robot`); a controller made for another robot
    (its `robot` attribute) is refused. With `meshcat`, a MeshcatVisualizer
    (illustration role) is added so runs can be recorded. The diagram is reusable: reset
    a context with `SetTimeStateAndParametersFrom(diagram.CreateDefaultContext())`.
    """
    robot = robot_description(scenario.robot)
    _check_controller_robot(controller, robot)
    builder = DiagramBuilder()
    plant, scene_graph, _ = AddRobot(
        builder,
        robot=robot,
        plant_config=scenario.plant_config,
        ground_friction=scenario.friction.values[0],
    )
    observation = builder.AddNamedSystem("observation", ObservationSystem(plant, robot))
    builder.Connect(plant.get_state_output_port(), observation.get_input_port())

    joint_pd = _AddJointPd(builder, plant, robot)
    command = AddVelocityCommand(builder, scenario.command)
    builder.AddNamedSystem("controller", controller)
    builder.Connect(observation.get_output_port(), controller.GetInputPort("observation"))
    builder.Connect(
        command.get_output_port(), controller.GetInputPort("commanded_forward_velocity")
    )
    builder.Connect(
        controller.GetOutputPort("desired_joint_positions"),
        joint_pd.GetInputPort("desired_joint_positions"),
    )

    friction = AddFrictionSchedule(builder, plant, scene_graph, scenario.friction)
    if scenario.pushes:
        AddPushes(builder, plant, scenario.pushes, robot=robot)
    faults = [AddMotorFault(builder, plant, fault, robot=robot) for fault in scenario.motor_faults]
    amputation_systems = [
        AddAmputation(builder, plant, scene_graph, amputation, meshcat=meshcat, robot=robot)
        for amputation in scenario.amputations
    ]
    context_perturbations: list[ContextPerturbation] = [friction, *faults, *amputation_systems]
    if controller.HasInputPort("amputated"):  # an expert told of the loss
        _ConnectAmputated(builder, controller, amputation_systems)
    if controller.HasInputPort("action"):  # driven from outside (drake_metaloco.gym)
        builder.ExportInput(controller.GetInputPort("action"), "action")
        builder.ExportOutput(observation.get_output_port(), "observation")

    visualizer = _AddVisualizer(builder, scene_graph, meshcat) if meshcat is not None else None
    diagram = builder.Build()
    diagram.set_name(name)
    return ScenarioDiagram(
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        robot=robot,
        observation=observation,
        controller=controller,
        command=command,
        context_perturbations=context_perturbations,
        visualizer=visualizer,
        meshcat=meshcat,
    )


def _AddJointPd(builder: DiagramBuilder, plant: MultibodyPlant, robot: RobotDescription) -> System:
    """The 250 Hz joint PD on the robot's joint state, driving the plant's actuation."""
    kp, kd = robot.pd_gains()
    joint_pd = builder.AddNamedSystem(
        "joint_pd", JointPdController(kp, kd, robot.joint_effort_limits())
    )
    selector = builder.AddNamedSystem("joint_state", MatrixGain(joint_state_selector(plant, robot)))
    builder.Connect(plant.get_state_output_port(), selector.get_input_port())
    builder.Connect(selector.get_output_port(), joint_pd.GetInputPort("estimated_state"))
    builder.Connect(joint_pd.GetOutputPort("control"), plant.get_actuation_input_port())
    return joint_pd


def _AddVisualizer(
    builder: DiagramBuilder, scene_graph: SceneGraph, meshcat: Meshcat
) -> MeshcatVisualizer:
    """A Meshcat visualizer at the replay's frame rate, and the ground's lines."""
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder,
        scene_graph,
        meshcat,
        MeshcatVisualizerParams(publish_period=1.0 / REPLAY_FRAMES_PER_SECOND),
    )
    AddGroundLines(meshcat)
    return visualizer


#: The replay's ground markings: lines every GROUND_LINE_SPACING_M over this area (m), so
#: that a still frame shows the ground sliding under the tracked robot.
GROUND_LINE_SPACING_M = 0.25
GROUND_LINE_WIDTH_M = 0.015
GROUND_LINE_AREA_M = ((-3.0, 15.0), (-4.0, 4.0))
GROUND_LINES_PATH = "/drake/ground_lines"


def AddGroundLines(meshcat: Meshcat) -> None:
    """Draws a grid of dark stripes on the ground (Meshcat's own grid lies inside the
    ground box) and hides Meshcat's world triad, which would stand still while the scene
    slides. One triangle mesh: a saved replay keeps meshes (not Meshcat's line objects)."""
    (x_low, x_high), (y_low, y_high) = GROUND_LINE_AREA_M
    half = GROUND_LINE_WIDTH_M / 2
    height = 0.0005  # just above the ground's top face
    quads = [
        ((x - half, y_low), (x + half, y_high))
        for x in np.arange(x_low, x_high + 1e-9, GROUND_LINE_SPACING_M)
    ] + [
        ((x_low, y - half), (x_high, y + half))
        for y in np.arange(y_low, y_high + 1e-9, GROUND_LINE_SPACING_M)
    ]
    vertices, faces = [], []
    for (x0, y0), (x1, y1) in quads:
        first = len(vertices)
        vertices += [(x0, y0, height), (x1, y0, height), (x1, y1, height), (x0, y1, height)]
        faces += [(first, first + 1, first + 2), (first, first + 2, first + 3)]
    meshcat.SetTriangleMesh(
        GROUND_LINES_PATH,
        np.array(vertices, dtype=float).T,
        np.array(faces, dtype=np.int32).T,
        Rgba(0.3, 0.35, 0.3, 1.0),
    )
    meshcat.SetProperty("/Axes", "visible", False)


def _check_controller_robot(controller: System, robot: RobotDescription) -> None:
    """ValueError where the controller was made for another robot than the scenario's."""
    own = getattr(controller, "robot", None)
    if isinstance(own, RobotDescription) and own.name != robot.name:
        raise ValueError(
            f"the controller is made for the {own.name}; the scenario's robot is the "
            f"{robot.name} (make_controller(..., robot=robot_description({robot.name!r})))"
        )


def _ConnectAmputated(builder: DiagramBuilder, controller: System, amputations: list) -> None:
    """Feeds the scenario's amputation flag to the controller (0 without an amputation)."""
    if len(amputations) > 1:
        raise ValueError("a controller told of the loss needs at most one amputation")
    if amputations:
        builder.Connect(
            amputations[0].GetOutputPort("amputated"), controller.GetInputPort("amputated")
        )
        return
    never = builder.AddNamedSystem("no_amputation", ConstantVectorSource([0.0]))
    builder.Connect(never.get_output_port(), controller.GetInputPort("amputated"))
