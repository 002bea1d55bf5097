"""Amputation: a leg's lower part gone from a time on, with state and action sizes kept."""

# No `from __future__ import annotations`: yaml_load_typed needs AmputationConfig's real types.
import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Meshcat, Role, SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem

from drake_metaloco.blocks.schedule import MAX_TIME_S, ConfigError, check_number
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.robots import RobotDescription, robot_description

# Mass left on the amputated lower leg: small enough not to matter, large enough
# to keep the mass matrix well conditioned.
_REMAINING_MASS_KG = 1e-5


@dataclasses.dataclass
class AmputationConfig:
    """A leg's lower part gone from `start_s` on, or from a time drawn by seed.

    With `random_start_s: [low, high]` the loss time is drawn uniformly in that interval
    (on the 50 Hz grid) for each seed, and `start_s` is ignored: training episodes that
    lose the leg at a different moment of the gait each time.
    """

    leg: str = "front_right"
    start_s: float = 0.0
    random_start_s: list[float] = dataclasses.field(default_factory=list)

    def validate(self, robot: RobotDescription | None = None) -> None:
        """Raises ConfigError naming the first impossible value and its valid range, for
        `robot`'s legs (default: SpotMicro's)."""
        robot = robot if robot is not None else robot_description()
        if self.leg not in robot.leg_names:
            raise ConfigError(f"unknown leg {self.leg!r}; valid legs: {', '.join(robot.leg_names)}")
        check_number(self.start_s, "amputation start_s", 0.0, MAX_TIME_S)
        if self.random_start_s:
            if len(self.random_start_s) != 2:
                raise ConfigError(
                    "amputation random_start_s: need [low, high], got "
                    f"{len(self.random_start_s)} values"
                )
            for value in self.random_start_s:
                check_number(value, "amputation random_start_s", 0.0, MAX_TIME_S)
            if self.random_start_s[0] > self.random_start_s[1]:
                raise ConfigError("amputation random_start_s: need low <= high")


def random_loss_step(random_start_s: Sequence[float], seed: int) -> int:
    """The 50 Hz step at which an episode of `seed` loses the leg, for `random_start_s`."""
    low, high = (round(t / CONTROL_PERIOD_S) for t in random_start_s)
    return int(np.random.default_rng([seed, 0xA4B7]).integers(low, high + 1))


class Amputation(LeafSystem):
    """Removes a leg's lower part (calf and foot) from `start_s` on.

    The lower part is the leg's `lower_leg_bodies` in the robot's description (the
    SpotMicro's lower leg, which carries its foot; a calf and a foot's body of its own).
    The leg's last joint (the knee) is locked, the lower part keeps a negligible mass and
    loses its proximity role, so it no longer touches anything; the joints stay in the
    state and the controllers keep commanding all of them (as a real robot's would). In a Meshcat
    recording the part disappears at `start_s`. The `amputated` output (1 from the loss
    on) is what an expert told of the loss reads (`MpcConfig.stance_after_loss`). With
    `random_start_s = (low, high)` the loss time is a parameter of the context drawn by
    `SetSeed`, uniform on the 50 Hz grid in [low, high], so one diagram serves episodes
    that lose the leg at different moments of the gait.

    .. pydrake_system::

        name: Amputation
        output_ports:
        - amputated

    Args:
        plant: the robot's plant.
        scene_graph: its SceneGraph.
        leg: one of the robot's `leg_names`.
        start_s: when the part is gone (0 for a robot that starts on three legs).
        random_start_s: if given, (low, high): the loss time is drawn by seed instead.
        meshcat: where the replay is recorded, if any.
        meshcat_prefix: the MeshcatVisualizer's prefix for illustration geometry.
        robot: the robot's description (default: SpotMicro).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        scene_graph: SceneGraph,
        leg: str,
        start_s: float = 0.0,
        *,
        random_start_s: Sequence[float] | None = None,
        meshcat: Meshcat | None = None,
        meshcat_prefix: str = "visualizer",
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__()
        robot = robot if robot is not None else robot_description()
        AmputationConfig(leg, start_s, list(random_start_s or [])).validate(robot)
        description = robot.leg(leg)
        self._plant = plant
        self._scene_graph = scene_graph
        self._leg = leg
        self._random_start_s = None if random_start_s is None else tuple(random_start_s)
        self._start_s_index = self.DeclareNumericParameter(BasicVector([start_s]))
        self._lower_leg_bodies = tuple(plant.GetBodyByName(b) for b in description.lower_leg_bodies)
        self._knee = plant.GetJointByName(description.model_joints[-1])
        inspector = scene_graph.model_inspector()
        self._proximity_ids = tuple(
            geometry_id
            for body in self._lower_leg_bodies
            for geometry_id in inspector.GetGeometries(
                plant.GetBodyFrameIdOrThrow(body.index()), Role.kProximity
            )
        )
        self._meshcat = meshcat
        self._meshcat_paths = tuple(
            f"{meshcat_prefix}/{plant.GetModelInstanceName(body.model_instance())}/{body.name()}"
            for body in self._lower_leg_bodies
        )
        self.DeclareVectorOutputPort("amputated", 1, self.CalcAmputated)

    @property
    def leg(self) -> str:
        return self._leg

    def SetSeed(self, context: Context, seed: int) -> None:
        if self._random_start_s is None:
            return
        step = random_loss_step(self._random_start_s, seed)
        self.set_start_time(context, float(step * CONTROL_PERIOD_S))  # on the 50 Hz grid

    def start_time(self, context: Context) -> float:
        """When the part is gone in this episode (seconds)."""
        return float(context.get_numeric_parameter(self._start_s_index).GetAtIndex(0))

    def set_start_time(self, context: Context, start_s: float) -> None:
        context.get_mutable_numeric_parameter(self._start_s_index).SetAtIndex(0, start_s)

    def amputated_at(self, context: Context, time: float) -> bool:
        return time >= self.start_time(context)

    def CalcAmputated(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self.amputated_at(context, context.get_time())))

    def is_applied(self, root_context: Context) -> bool:
        """Whether the part is gone in this context."""
        scene_graph_context = self._scene_graph.GetMyContextFromRoot(root_context)
        inspector = self._scene_graph.get_query_output_port().Eval(scene_graph_context).inspector()
        return all(inspector.GetProximityProperties(g) is None for g in self._proximity_ids)

    def ApplyToContext(self, root_context: Context) -> None:
        time = root_context.get_time()
        own_context = self.GetMyContextFromRoot(root_context)
        if not self.amputated_at(own_context, time) or self.is_applied(root_context):
            return
        plant_context = self._plant.GetMyMutableContextFromRoot(root_context)
        scene_graph_context = self._scene_graph.GetMyMutableContextFromRoot(root_context)
        for geometry_id in self._proximity_ids:
            self._scene_graph.RemoveRole(
                scene_graph_context, self._plant.get_source_id(), geometry_id, Role.kProximity
            )
        for body in self._lower_leg_bodies:
            body.SetSpatialInertiaInBodyFrame(
                plant_context, SpatialInertia.SolidSphereWithMass(_REMAINING_MASS_KG, 0.005)
            )
        self._knee.set_angular_rate(plant_context, 0.0)
        self._knee.Lock(plant_context)
        if self._meshcat is not None:
            for path in self._meshcat_paths:
                self._meshcat.SetProperty(path, "visible", False, time_in_recording=time)

    def ShowInMeshcat(self) -> None:
        """Makes the part visible again (at the start of a new recording)."""
        if self._meshcat is not None:
            for path in self._meshcat_paths:
                self._meshcat.SetProperty(path, "visible", True, time_in_recording=0.0)


def AddAmputation(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    config: AmputationConfig,
    *,
    meshcat: Meshcat | None = None,
    robot: RobotDescription | None = None,
) -> Amputation:
    """Adds the amputation of `config` as the system "amputation_<leg>"."""
    return builder.AddNamedSystem(
        f"amputation_{config.leg}",
        Amputation(
            plant,
            scene_graph,
            config.leg,
            config.start_s,
            random_start_s=config.random_start_s or None,
            meshcat=meshcat,
            robot=robot,
        ),
    )
