"""Forces on the base: constant "wind" over an interval, or short impulses."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce_
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context, LeafSystem


@dataclasses.dataclass(frozen=True)
class ForceInterval:
    """A force (N, world frame) on the base origin during [start_s, start_s + duration_s)."""

    start_s: float
    duration_s: float
    force_N: tuple[float, float, float]

    def active(self, time: float) -> bool:
        return self.start_s <= time < self.start_s + self.duration_s


class BaseForceSchedule(LeafSystem):
    """Applies scheduled forces to one body; overlapping intervals add up.

    .. pydrake_system::

        name: BaseForceSchedule
        output_ports:
        - applied_spatial_force

    Args:
        body_index: the body pushed (the SpotMicro base).
        intervals: when and how hard it is pushed.
    """

    def __init__(self, body_index: BodyIndex, intervals: Sequence[ForceInterval]) -> None:
        super().__init__()
        self._body_index = body_index
        self._intervals = tuple(intervals)
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce_[float]()]),
            self.CalcAppliedSpatialForce,
        )

    def force_at(self, time: float) -> np.ndarray:
        """The total force (N, world frame) scheduled at `time`."""
        total = np.zeros(3)
        for interval in self._intervals:
            if interval.active(time):
                total += interval.force_N
        return total

    def CalcAppliedSpatialForce(self, context: Context, output: AbstractValue) -> None:
        applied = ExternallyAppliedSpatialForce_[float]()
        applied.body_index = self._body_index
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(np.zeros(3), self.force_at(context.get_time()))
        output.set_value([applied])
