"""The SpotMicro MultibodyPlant and SceneGraph on flat ground."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, ProximityProperties, Role, RoleAssign, SceneGraph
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

from drake_metaloco import robot

GROUND_NAME = "ground"


def default_plant_config() -> MultibodyPlantConfig:
    """SAP at 4 ms, one plant step per 250 Hz PD tick: stands still (height jitter ~1e-5 m)
    and runs a 10 s episode well over 10× faster than real time on two cores."""
    return MultibodyPlantConfig(time_step=0.004, discrete_contact_approximation="sap")


def AddSpotMicro(
    builder: DiagramBuilder,
    *,
    plant_config: MultibodyPlantConfig | None = None,
    ground_friction: float = 0.8,
) -> tuple[MultibodyPlant, SceneGraph, ModelInstanceIndex]:
    """Adds the plant (named "plant"), the SpotMicro at its nominal stance and the ground.

    Every collision geometry, the ground's and the robot's, gets the same friction
    coefficient, because Drake combines two frictions as 2·μ1·μ2/(μ1 + μ2).
    """
    config = plant_config if plant_config is not None else default_plant_config()
    if config.time_step <= 0:
        raise ValueError("plant_config.time_step must be positive: the joint PD is discrete")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(robot.package_xml_path()))
    (model_instance,) = parser.AddModels(url=robot.MODEL_URL)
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
    _check_actuator_order(plant)
    for name, angle in zip(robot.JOINT_NAMES, robot.nominal_joint_positions(), strict=True):
        plant.GetJointByName(name, model_instance).set_default_angle(angle)
    base = plant.GetBodyByName(robot.BASE_BODY_NAME, model_instance)
    plant.SetDefaultFloatingBaseBodyPose(
        base, RigidTransform([0.0, 0.0, robot.standing_base_height() + 0.002])
    )
    return plant, scene_graph, model_instance


def _set_model_friction(plant: MultibodyPlant, scene_graph: SceneGraph, mu: float) -> None:
    inspector = scene_graph.model_inspector()
    for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
        properties = ProximityProperties(inspector.GetProximityProperties(geometry_id))
        properties.UpdateProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
        scene_graph.AssignRole(plant.get_source_id(), geometry_id, properties, RoleAssign.kReplace)


def _check_actuator_order(plant: MultibodyPlant) -> None:
    names = tuple(
        plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()
    )
    if names != robot.JOINT_NAMES:
        raise RuntimeError(f"actuator order {names} differs from robot.JOINT_NAMES")


def joint_state_selector(plant: MultibodyPlant) -> np.ndarray:
    """Matrix that maps the plant state to [q; v] of the 12 joints in robot order."""
    indices = [plant.GetJointByName(name).index() for name in robot.JOINT_NAMES]
    return plant.MakeStateSelectorMatrix(indices)
