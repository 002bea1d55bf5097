"""Ground friction that is constant or changes over time (piecewise linear)."""

# No `from __future__ import annotations`: yaml_load_typed needs FrictionConfig's real types.
import dataclasses
from collections.abc import Sequence

from pydrake.geometry import Role, RoleAssign, SceneGraph
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem

from drake_metaloco.blocks.schedule import (
    ConfigError,
    check_number,
    check_schedule,
    piecewise_linear,
)

_FRICTION_PROPERTY = ("material", "coulomb_friction")


#: The largest friction coefficient a scenario may ask for.
MAX_FRICTION = 10.0


@dataclasses.dataclass
class FrictionConfig:
    """Piecewise-linear friction coefficient μ(t); a repeated time is a step."""

    times_s: list[float] = dataclasses.field(default_factory=lambda: [0.0])
    values: list[float] = dataclasses.field(default_factory=lambda: [0.8])

    def validate(self) -> None:
        """Raises ConfigError naming the first impossible value and its valid range."""
        check_schedule(self.times_s, self.values, "friction")
        for value in self.values:
            if isinstance(value, int | float) and value < 0:
                raise ConfigError(f"friction must be non-negative, got {list(self.values)}")
            check_number(value, "friction values", 0.0, MAX_FRICTION)


class FrictionSchedule(LeafSystem):
    """Schedules the friction coefficient between the feet (and body) and the ground.

    Drake combines the frictions of two touching geometries as 2·μ1·μ2/(μ1 + μ2), so
    every proximity geometry of the plant gets the scheduled μ: the friction in force
    at any foot contact is then exactly the scheduled value. It has no ports: it changes
    the SceneGraph's context between steps (`ApplyToContext`).

    .. pydrake_system::

        name: FrictionSchedule

    Args:
        plant: the plant.
        scene_graph: its SceneGraph, in the same diagram.
        times_s: the knots' times of the piecewise-linear schedule of μ.
        values: μ at those times (≥ 0).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        scene_graph: SceneGraph,
        times_s: Sequence[float],
        values: Sequence[float],
    ) -> None:
        super().__init__()
        FrictionConfig(list(times_s), list(values)).validate()
        self._times_s = tuple(float(t) for t in times_s)
        self._values = tuple(float(v) for v in values)
        self._plant = plant
        self._scene_graph = scene_graph
        inspector = scene_graph.model_inspector()
        self._geometry_ids = tuple(
            geometry_id
            for geometry_id in inspector.GetAllGeometryIds(Role.kProximity)
            if inspector.BelongsToSource(geometry_id, plant.get_source_id())
        )

    def friction_at(self, time: float) -> float:
        return piecewise_linear(self._times_s, self._values, time)

    def ApplyToContext(self, root_context: Context) -> None:
        mu = self.friction_at(root_context.get_time())
        scene_graph_context = self._scene_graph.GetMyMutableContextFromRoot(root_context)
        inspector = self._scene_graph.get_query_output_port().Eval(scene_graph_context).inspector()
        for geometry_id in self._geometry_ids:
            properties = inspector.GetProximityProperties(geometry_id)
            if properties is None:  # an amputated part
                continue
            current = properties.GetProperty(*_FRICTION_PROPERTY)
            if current.static_friction() == mu and current.dynamic_friction() == mu:
                continue
            updated = type(properties)(properties)
            updated.UpdateProperty(*_FRICTION_PROPERTY, CoulombFriction(mu, mu))
            self._scene_graph.AssignRole(
                scene_graph_context,
                self._plant.get_source_id(),
                geometry_id,
                updated,
                RoleAssign.kReplace,
            )


def AddFrictionSchedule(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    config: FrictionConfig,
) -> FrictionSchedule:
    """Adds the schedule of `config` as the system "friction"."""
    return builder.AddNamedSystem(
        "friction", FrictionSchedule(plant, scene_graph, config.times_s, config.values)
    )


def friction_in_force(scene_graph: SceneGraph, root_context: Context) -> list[float]:
    """The dynamic friction of every proximity geometry, as the plant sees it now."""
    scene_graph_context = scene_graph.GetMyContextFromRoot(root_context)
    inspector = scene_graph.get_query_output_port().Eval(scene_graph_context).inspector()
    frictions = []
    for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
        properties = inspector.GetProximityProperties(geometry_id)
        frictions.append(properties.GetProperty(*_FRICTION_PROPERTY).dynamic_friction())
    return frictions
