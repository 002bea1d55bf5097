"""Forces on the base: constant "wind" over an interval, or short impulses."""

# No `from __future__ import annotations`: yaml_load_typed needs PushConfig's real types.
import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce_, MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem

from drake_metaloco import robot
from drake_metaloco.blocks.schedule import MAX_TIME_S, ConfigError, check_number

# A push of more than 100 N (4.4 times the robot's 22.8 N weight; the paper's pushes are
# 10 N) is not an experiment with this robot but a way to make the physics diverge.
MAX_PUSH_FORCE_N = 100.0


@dataclasses.dataclass
class PushConfig:
    """A force (N, world frame) on the base origin during [start_s, start_s + duration_s)."""

    start_s: float = 0.0
    duration_s: float = 0.2
    force_N: list[float] = dataclasses.field(default_factory=lambda: [0.0, 10.0, 0.0])

    def active(self, time: float) -> bool:
        return self.start_s <= time < self.start_s + self.duration_s

    def validate(self) -> None:
        """Raises ConfigError naming the first impossible value and its valid range."""
        if len(self.force_N) != 3:
            raise ConfigError(f"push force_N must have 3 components, got {self.force_N}")
        if isinstance(self.duration_s, int | float) and self.duration_s <= 0:
            raise ConfigError(f"push duration_s must be positive, got {self.duration_s}")
        check_number(self.start_s, "push start_s", 0.0, MAX_TIME_S)
        check_number(self.duration_s, "push duration_s", 0.0, MAX_TIME_S, infinite_high=True)
        for component in self.force_N:
            check_number(component, "push force_N", -MAX_PUSH_FORCE_N, MAX_PUSH_FORCE_N)
        if math.hypot(*self.force_N) > MAX_PUSH_FORCE_N:
            raise ConfigError(
                f"push force_N {self.force_N} is over {MAX_PUSH_FORCE_N:g} N in magnitude"
            )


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

    def __init__(self, body_index: BodyIndex, intervals: Sequence[PushConfig]) -> None:
        super().__init__()
        for interval in intervals:
            interval.validate()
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


def AddPushes(
    builder: DiagramBuilder, plant: MultibodyPlant, pushes: Sequence[PushConfig]
) -> BaseForceSchedule:
    """Adds the pushes on the base as the system "push", wired to the plant."""
    base = plant.GetBodyByName(robot.BASE_BODY_NAME)
    schedule = builder.AddNamedSystem("push", BaseForceSchedule(base.index(), pushes))
    builder.Connect(schedule.get_output_port(), plant.get_applied_spatial_force_input_port())
    return schedule
