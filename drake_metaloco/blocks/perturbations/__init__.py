"""Perturbation injectors: pushes, ground friction, blocked motors and amputation.

Pushes act through the plant's `applied_spatial_force` port. The others must change
the plant's or SceneGraph's context, which a LeafSystem's own events cannot reach:
they are LeafSystems that output their scheduled value and implement
`ContextPerturbation.ApplyToContext`, which the stepping loop calls at every 50 Hz
boundary (`drake_metaloco.programs.simulate`).
"""

from typing import Protocol

from pydrake.systems.framework import Context


class ContextPerturbation(Protocol):
    """A perturbation applied to the plant or SceneGraph context between time steps."""

    def ApplyToContext(self, root_context: Context) -> None:
        """Makes the plant's and SceneGraph's contexts match the schedule at this time."""
