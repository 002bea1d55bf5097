"""A robot's MultibodyPlant and SceneGraph on flat ground, built from its description."""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources

import numpy as np
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    GeometrySet,
    ProximityProperties,
    Role,
    RoleAssign,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder

from drake_metaloco.robots import RobotDescription, RobotDescriptionError, robot_description

GROUND_NAME = "ground"
#: How far above its standing height the robot starts (m): it settles onto its feet.
START_CLEARANCE_M = 0.002


def default_plant_config() -> MultibodyPlantConfig:
    """SAP at 4 ms, one plant step per 250 Hz PD tick: stands still (height jitter ~1e-5 m)
    and runs a 10 s episode well over 10× faster than real time on two cores."""
    return MultibodyPlantConfig(time_step=0.004, discrete_contact_approximation="sap")


#: The values Drake accepts for each text field of a MultibodyPlantConfig.
PLANT_CONFIG_CHOICES = {
    "contact_model": ("point", "hydroelastic", "hydroelastic_with_fallback"),
    "discrete_contact_approximation": ("", "tamsi", "sap", "similar", "lagged"),
    "contact_surface_representation": ("triangle", "polygon"),
}
#: The ranges of its numbers besides time_step (the scenario's own check): low, high and
#: whether low itself is refused (Drake asks for a strictly positive allowance and tolerance).
PLANT_CONFIG_RANGES = {
    "penetration_allowance": (0.0, 1.0, True),
    "stiction_tolerance": (0.0, 10.0, True),
    "sap_near_rigid_threshold": (0.0, 1e3, False),
}


def check_plant_config(config: MultibodyPlantConfig) -> None:
    """Raises ValueError naming the first plant_config value Drake would refuse (later, and
    as a traceback or an abort) and the valid choices or range."""
    for name, choices in PLANT_CONFIG_CHOICES.items():
        if getattr(config, name) not in choices:
            raise ValueError(
                f"plant_config.{name} must be one of {', '.join(map(repr, choices))}, got "
                f"{getattr(config, name)!r}"
            )
    for name, (low, high, open_low) in PLANT_CONFIG_RANGES.items():
        value = getattr(config, name)
        if not (low < value if open_low else low <= value) or not value <= high:  # NaN too
            bound = "(" if open_low else "["
            raise ValueError(
                f"plant_config.{name} must be in {bound}{low:g}, {high:g}], got {value}"
            )


def AddRobot(
    builder: DiagramBuilder,
    *,
    robot: RobotDescription | None = None,
    plant_config: MultibodyPlantConfig | None = None,
    ground_friction: float = 0.8,
) -> tuple[MultibodyPlant, SceneGraph, ModelInstanceIndex]:
    """Adds the plant (named "plant"), the robot (default: SpotMicro) at its nominal
    stance and the ground.

    Every collision geometry, the ground's and the robot's, gets the same friction
    coefficient, because Drake combines two frictions as 2·μ1·μ2/(μ1 + μ2). A leg's
    parts never collide with each other (`filter_collisions_within_legs`). Raises
    RobotDescriptionError where the description does not fit its model (a joint, body
    or foot it names that the model lacks, another actuator order).
    """
    robot = robot if robot is not None else robot_description()
    config = plant_config if plant_config is not None else default_plant_config()
    if config.time_step <= 0:
        raise ValueError("plant_config.time_step must be positive: the joint PD is discrete")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    model_instance = add_robot_model(Parser(plant), robot)
    friction = CoulombFriction(ground_friction, ground_friction)
    # A thick box rather than a HalfSpace: Meshcat draws it, and Drake warns about
    # half-spaces in plants that support deformable contact.
    ground_box = RigidTransform([0.0, 0.0, -0.5])
    plant.RegisterCollisionGeometry(
        plant.world_body(), ground_box, Box(100.0, 100.0, 1.0), GROUND_NAME, friction
    )
    plant.RegisterVisualGeometry(
        plant.world_body(),
        ground_box,
        Box(100.0, 100.0, 1.0),
        GROUND_NAME,
        np.array([0.55, 0.6, 0.55, 1.0]),
    )
    _set_model_friction(plant, scene_graph, ground_friction)
    plant.Finalize()
    check_actuator_order(plant, robot)
    filter_collisions_within_legs(plant, scene_graph, robot)
    for name, angle in zip(robot.model_joint_names, robot.nominal_joint_positions(), strict=True):
        plant.GetJointByName(name, model_instance).set_default_angle(angle)
    base = plant.GetBodyByName(robot.base_body, model_instance)
    height = standing_base_height(plant, scene_graph, robot)
    plant.SetDefaultFloatingBaseBodyPose(
        base, RigidTransform([0.0, 0.0, height + START_CLEARANCE_M])
    )
    return plant, scene_graph, model_instance


def AddSpotMicro(
    builder: DiagramBuilder,
    *,
    plant_config: MultibodyPlantConfig | None = None,
    ground_friction: float = 0.8,
) -> tuple[MultibodyPlant, SceneGraph, ModelInstanceIndex]:
    """`AddRobot` for the SpotMicro."""
    return AddRobot(builder, plant_config=plant_config, ground_friction=ground_friction)


def add_robot_model(parser: Parser, robot: RobotDescription) -> ModelInstanceIndex:
    """Adds the robot's model to the parser's plant (not finalized), checks that it has
    the joints and bodies the description names, and sets the actuators' reflected
    inertia where the description gives one."""
    package_map = parser.package_map()
    for package, module in robot.model_packages:
        if not package_map.Contains(package):
            package_map.Add(package, str(_package_directory(robot, module)))
    (model_instance,) = parser.AddModels(url=robot.model_url)
    plant = parser.plant()
    _check_model_names(plant, model_instance, robot)
    if robot.reflected_inertia_kg_m2 is not None:
        actuators = _actuators_by_joint(plant, model_instance)
        inertias = robot.per_joint(robot.reflected_inertia_kg_m2)
        for name, inertia in zip(robot.model_joint_names, inertias, strict=True):
            actuators[name].set_default_rotor_inertia(float(inertia))
            actuators[name].set_default_gear_ratio(1.0)
    return model_instance


def _package_directory(robot: RobotDescription, module: str):
    try:
        return resources.files(module)
    except ModuleNotFoundError:
        hint = f": {robot.model_install_hint}" if robot.model_install_hint else ""
        raise RobotDescriptionError(
            f"robot {robot.name!r}: its model needs the Python package {module!r}, which is "
            f"not installed{hint}"
        ) from None


def _actuators_by_joint(plant: MultibodyPlant, model_instance: ModelInstanceIndex) -> dict:
    actuators = {}
    for index in plant.GetJointActuatorIndices():  # by instance only once finalized
        actuator = plant.get_joint_actuator(index)
        if actuator.model_instance() == model_instance:
            actuators[actuator.joint().name()] = actuator
    return actuators


def _check_model_names(
    plant: MultibodyPlant, model_instance: ModelInstanceIndex, robot: RobotDescription
) -> None:
    """RobotDescriptionError naming the first joint or body of the description that the
    model does not have, or a joint without an actuator."""
    where = f"robot {robot.name!r} ({robot.model_url})"
    joints = {plant.get_joint(i).name() for i in plant.GetJointIndices(model_instance)}
    actuated = _actuators_by_joint(plant, model_instance)
    for leg in robot.legs:
        for joint in leg.model_joints:
            if joint not in joints:
                raise RobotDescriptionError(
                    f"{where}, leg {leg.name!r}: no joint {joint!r} in the model; its "
                    f"actuated joints: {', '.join(actuated)}"
                )
            if joint not in actuated:
                raise RobotDescriptionError(
                    f"{where}, leg {leg.name!r}: joint {joint!r} has no actuator"
                )
    bodies = {plant.get_body(i).name() for i in plant.GetBodyIndices(model_instance)}
    if robot.base_body not in bodies:
        raise RobotDescriptionError(f"{where}: no base body {robot.base_body!r} in the model")
    for leg in robot.legs:
        if leg.foot_body not in bodies:
            raise RobotDescriptionError(
                f"{where}, leg {leg.name!r}: no foot body {leg.foot_body!r} in the model"
            )
        for body in leg.lower_leg_bodies:
            if body not in bodies:
                raise RobotDescriptionError(
                    f"{where}, leg {leg.name!r}: no lower-leg body {body!r} in the model"
                )


def check_actuator_order(plant: MultibodyPlant, robot: RobotDescription) -> None:
    """RobotDescriptionError unless the plant's actuators are the description's joints in
    its joint order (the order of the actuation input the PD drives)."""
    names = tuple(
        plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()
    )
    if names != robot.model_joint_names:
        raise RobotDescriptionError(
            f"robot {robot.name!r}: the model's actuators are in the order "
            f"{', '.join(names)}; the description's legs and joints must be in that order, "
            f"not {', '.join(robot.model_joint_names)}"
        )


def filter_collisions_within_legs(
    plant: MultibodyPlant, scene_graph: SceneGraph, robot: RobotDescription
) -> None:
    """Declares that the bodies of one leg (those its first joint moves) do not collide
    with each other, as most simulators load a model: models overlap a leg's shapes at
    its joints (a shoulder's cylinder and the thigh's box), which would otherwise push on
    each other all the time. (The SpotMicro's legs have one shape each, the foot.)"""
    for leg in robot.legs:
        first_joint = plant.GetJointByName(leg.model_joints[0])
        frames = [
            plant.GetBodyFrameIdOrThrow(index)
            for index in plant.GetBodiesKinematicallyAffectedBy([first_joint.index()])
        ]
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(GeometrySet(frames))
        )


def foot_spheres(
    plant: MultibodyPlant, scene_graph: SceneGraph, robot: RobotDescription
) -> list[tuple[np.ndarray, float]]:
    """(centre in the foot body's frame, radius) of each leg's foot sphere, in leg order;
    RobotDescriptionError naming the leg whose foot body has no collision sphere."""
    inspector = scene_graph.model_inspector()
    spheres = []
    for leg in robot.legs:
        body = plant.GetBodyByName(leg.foot_body)
        frame_id = plant.GetBodyFrameIdOrThrow(body.index())
        found = [
            (inspector.GetPoseInFrame(g).translation(), inspector.GetShape(g).radius())
            for g in inspector.GetGeometries(frame_id, Role.kProximity)
            if isinstance(inspector.GetShape(g), Sphere)
        ]
        if len(found) != 1:
            raise RobotDescriptionError(
                f"robot {robot.name!r}, leg {leg.name!r}: the foot body {leg.foot_body!r} "
                f"needs one collision sphere (the foot), has {len(found)}"
            )
        spheres.append(found[0])
    return spheres


def foot_positions(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    robot: RobotDescription,
    joint_positions: Sequence[float] | None = None,
) -> np.ndarray:
    """(legs, 3): the centre of each leg's foot sphere in the base frame, in leg order, at
    `joint_positions` (default the nominal pose), by the plant's kinematics."""
    angles = robot.nominal_joint_positions() if joint_positions is None else joint_positions
    context = plant.CreateDefaultContext()
    for name, angle in zip(robot.model_joint_names, angles, strict=True):
        plant.GetJointByName(name).set_angle(context, float(angle))
    plant.SetFreeBodyPose(context, plant.GetBodyByName(robot.base_body), RigidTransform())
    return np.array(
        [
            plant.CalcPointsPositions(
                context,
                plant.GetBodyByName(leg.foot_body).body_frame(),
                center,
                plant.world_frame(),
            )[:, 0]
            for leg, (center, _) in zip(
                robot.legs, foot_spheres(plant, scene_graph, robot), strict=True
            )
        ]
    )


def standing_base_height(
    plant: MultibodyPlant, scene_graph: SceneGraph, robot: RobotDescription
) -> float:
    """The height of a level base at which the lowest foot of the nominal pose touches
    flat ground, by the plant's kinematics."""
    radii = [radius for _, radius in foot_spheres(plant, scene_graph, robot)]
    return float(np.max(-foot_positions(plant, scene_graph, robot)[:, 2] + radii))


def _set_model_friction(plant: MultibodyPlant, scene_graph: SceneGraph, mu: float) -> None:
    inspector = scene_graph.model_inspector()
    for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
        properties = ProximityProperties(inspector.GetProximityProperties(geometry_id))
        properties.UpdateProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
        scene_graph.AssignRole(plant.get_source_id(), geometry_id, properties, RoleAssign.kReplace)


def joint_state_selector(
    plant: MultibodyPlant, robot: RobotDescription | None = None
) -> np.ndarray:
    """Matrix that maps the plant state to [q; v] of the robot's joints in its order."""
    robot = robot if robot is not None else robot_description()
    indices = [plant.GetJointByName(name).index() for name in robot.model_joint_names]
    return plant.MakeStateSelectorMatrix(indices)
