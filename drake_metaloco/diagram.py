"""One factory that turns a scenario and a controller into a named diagram.

command ──► controller ──► joint PD (250 Hz) ──► plant ──► observation ──┐
                ▲                                  ▲                    │
                └────────────── observation ───────┼────────────────────┘
                                 pushes, friction, motor faults, amputation
"""

from __future__ import annotations

import dataclasses

from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, System
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from drake_metaloco import robot
from drake_metaloco.blocks.command import VelocityCommandSource
from drake_metaloco.blocks.joint_pd import JointPdController
from drake_metaloco.blocks.observation import ObservationSystem
from drake_metaloco.blocks.perturbations import ContextPerturbation
from drake_metaloco.blocks.perturbations.amputation import Amputation
from drake_metaloco.blocks.perturbations.friction import FrictionSchedule
from drake_metaloco.blocks.perturbations.motor_fault import MotorFault
from drake_metaloco.blocks.perturbations.push import BaseForceSchedule, ForceInterval
from drake_metaloco.blocks.plant import AddSpotMicro, joint_state_selector
from drake_metaloco.scenario import Scenario

REPLAY_FRAMES_PER_SECOND = 32.0


@dataclasses.dataclass
class ScenarioDiagram:
    """A built scenario: the diagram and handles on the systems the stepping loop needs."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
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

    With `meshcat`, a MeshcatVisualizer (illustration role) is added so runs can be
    recorded. The diagram is reusable: reset a context with
    `SetTimeStateAndParametersFrom(diagram.CreateDefaultContext())`.
    """
    builder = DiagramBuilder()
    plant, scene_graph, _ = AddSpotMicro(
        builder,
        plant_config=scenario.plant_config,
        ground_friction=scenario.friction.values[0],
    )
    observation = builder.AddNamedSystem("observation", ObservationSystem(plant))
    builder.Connect(plant.get_state_output_port(), observation.get_input_port())

    kp, kd = robot.JointPdGains().per_joint()
    joint_pd = builder.AddNamedSystem("joint_pd", JointPdController(kp, kd, robot.EFFORT_LIMIT))
    selector = builder.AddNamedSystem("joint_state", MatrixGain(joint_state_selector(plant)))
    builder.Connect(plant.get_state_output_port(), selector.get_input_port())
    builder.Connect(selector.get_output_port(), joint_pd.GetInputPort("estimated_state"))
    builder.Connect(joint_pd.GetOutputPort("control"), plant.get_actuation_input_port())

    command = builder.AddNamedSystem(
        "velocity_command",
        VelocityCommandSource(
            scenario.command.times_s,
            scenario.command.values,
            random_interval_s=scenario.command.random_interval_s,
            random_low=scenario.command.random_low,
            random_high=scenario.command.random_high,
        ),
    )
    builder.AddNamedSystem("controller", controller)
    builder.Connect(observation.get_output_port(), controller.GetInputPort("observation"))
    builder.Connect(
        command.get_output_port(), controller.GetInputPort("commanded_forward_velocity")
    )
    builder.Connect(
        controller.GetOutputPort("desired_joint_positions"),
        joint_pd.GetInputPort("desired_joint_positions"),
    )

    context_perturbations: list[ContextPerturbation] = []
    friction = builder.AddNamedSystem(
        "friction",
        FrictionSchedule(plant, scene_graph, scenario.friction.times_s, scenario.friction.values),
    )
    context_perturbations.append(friction)
    if scenario.pushes:
        base = plant.GetBodyByName(robot.BASE_BODY_NAME)
        intervals = [
            ForceInterval(push.start_s, push.duration_s, tuple(push.force_N))
            for push in scenario.pushes
        ]
        pushes = builder.AddNamedSystem("push", BaseForceSchedule(base.index(), intervals))
        builder.Connect(pushes.get_output_port(), plant.get_applied_spatial_force_input_port())
    for fault in scenario.motor_faults:
        context_perturbations.append(
            builder.AddNamedSystem(
                f"motor_fault_{fault.joint}",
                MotorFault(plant, fault.joint, fault.angle_rad, fault.start_s, fault.end_s),
            )
        )
    amputation_systems = []
    for amputation in scenario.amputations:
        amputation_systems.append(
            builder.AddNamedSystem(
                f"amputation_{amputation.leg}",
                Amputation(
                    plant,
                    scene_graph,
                    amputation.leg,
                    amputation.start_s,
                    random_start_s=amputation.random_start_s or None,
                    meshcat=meshcat,
                ),
            )
        )
    context_perturbations.extend(amputation_systems)

    if controller.HasInputPort("amputated"):  # an expert told of the loss
        _ConnectAmputated(builder, controller, amputation_systems)

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder,
            scene_graph,
            meshcat,
            MeshcatVisualizerParams(publish_period=1.0 / REPLAY_FRAMES_PER_SECOND),
        )
    diagram = builder.Build()
    diagram.set_name(name)
    return ScenarioDiagram(
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        observation=observation,
        controller=controller,
        command=command,
        context_perturbations=context_perturbations,
        visualizer=visualizer,
        meshcat=meshcat,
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
