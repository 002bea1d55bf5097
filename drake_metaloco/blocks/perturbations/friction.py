"""Ground friction that is constant or changes over time (piecewise linear)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Role, RoleAssign, SceneGraph
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem

_FRICTION_PROPERTY = ("material", "coulomb_friction")


def validate_schedule(times_s: Sequence[float], values: Sequence[float], what: str) -> None:
    """Raises ValueError unless `times_s` is non-decreasing and matches `values`."""
    if len(times_s) == 0 or len(times_s) != len(values):
        raise ValueError(f"{what}: times_s and values must be non-empty and of the same length")
    if np.any(np.diff(times_s) < 0):
        raise ValueError(f"{what}: times_s must be non-decreasing, got {list(times_s)}")


def piecewise_linear(times_s: Sequence[float], values: Sequence[float], time: float) -> float:
    """Linear between knots, constant outside; a repeated time is a step (right value wins)."""
    times = np.asarray(times_s, float)
    knot = int(np.searchsorted(times, time, side="right"))
    if knot == 0:
        return float(values[0])
    if knot == len(times):
        return float(values[-1])
    t0, t1 = times[knot - 1], times[knot]
    v0, v1 = values[knot - 1], values[knot]
    return float(v0 + (v1 - v0) * (time - t0) / (t1 - t0))


class FrictionSchedule(LeafSystem):
    """Schedules the friction coefficient between the feet (and body) and the ground.

    Drake combines the frictions of two touching geometries as 2·μ1·μ2/(μ1 + μ2), so
    every proximity geometry of the plant gets the scheduled μ: the friction in force
    at any foot contact is then exactly the scheduled value.

    .. pydrake_system::

        name: FrictionSchedule
        output_ports:
        - friction_coefficient

    Args:
        plant, scene_graph: the plant and its SceneGraph, in the same diagram.
        times_s, values: knots of the piecewise-linear schedule of μ (≥ 0).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        scene_graph: SceneGraph,
        times_s: Sequence[float],
        values: Sequence[float],
    ) -> None:
        super().__init__()
        validate_schedule(times_s, values, "friction")
        if min(values) < 0:
            raise ValueError(f"friction must be non-negative, got {list(values)}")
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
        self.DeclareVectorOutputPort("friction_coefficient", 1, self.CalcFrictionCoefficient)

    def friction_at(self, time: float) -> float:
        return piecewise_linear(self._times_s, self._values, time)

    def CalcFrictionCoefficient(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self.friction_at(context.get_time()))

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


def friction_in_force(scene_graph: SceneGraph, root_context: Context) -> list[float]:
    """The dynamic friction of every proximity geometry, as the plant sees it now."""
    scene_graph_context = scene_graph.GetMyContextFromRoot(root_context)
    inspector = scene_graph.get_query_output_port().Eval(scene_graph_context).inspector()
    frictions = []
    for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
        properties = inspector.GetProximityProperties(geometry_id)
        frictions.append(properties.GetProperty(*_FRICTION_PROPERTY).dynamic_friction())
    return frictions
