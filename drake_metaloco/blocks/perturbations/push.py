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
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem

from drake_metaloco.blocks.schedule import MAX_TIME_S, ConfigError, check_number
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.robots import RobotDescription, robot_description

# A push of more than 100 N (4.4 times the robot's 22.8 N weight; the paper's pushes are
# 10 N) is not an experiment with this robot but a way to make the physics diverge.
MAX_PUSH_FORCE_N = 100.0


# The largest horizontal turn a random push direction may be given (a full turn).
MAX_RANDOM_YAW_DEG = 180.0


@dataclasses.dataclass
class PushConfig:
    """A force (N, world frame) on the base origin during [start_s, start_s + duration_s).

    A push can be drawn by seed, for training on pushes and for studies of them:
    `random_start_s: [low, high]` draws its start (on the 50 Hz grid; `start_s` is then
    ignored), `random_yaw_deg: [low, high]` turns `force_N` about the vertical by an angle
    drawn in that range, and `random_scale: [low, high]` multiplies it by a drawn factor.
    """

    start_s: float = 0.0
    duration_s: float = 0.2
    force_N: list[float] = dataclasses.field(default_factory=lambda: [0.0, 10.0, 0.0])
    random_start_s: list[float] = dataclasses.field(default_factory=list)
    random_yaw_deg: list[float] = dataclasses.field(default_factory=list)
    random_scale: list[float] = dataclasses.field(default_factory=list)

    @property
    def is_random(self) -> bool:
        return bool(self.random_start_s or self.random_yaw_deg or self.random_scale)

    def drawn(self, rng: np.random.Generator) -> tuple[float, np.ndarray]:
        """The start (s) and force (N) of one episode's push, drawn with `rng`."""
        start_s = self.start_s
        if self.random_start_s:
            low, high = (round(t / CONTROL_PERIOD_S) for t in self.random_start_s)
            start_s = float(rng.integers(low, high + 1) * CONTROL_PERIOD_S)
        yaw = math.radians(rng.uniform(*self.random_yaw_deg)) if self.random_yaw_deg else 0.0
        scale = rng.uniform(*self.random_scale) if self.random_scale else 1.0
        fx, fy, fz = self.force_N
        force = scale * np.array(
            [fx * math.cos(yaw) - fy * math.sin(yaw), fx * math.sin(yaw) + fy * math.cos(yaw), fz]
        )
        return start_s, force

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
        ranges = (
            ("random_start_s", self.random_start_s, 0.0, MAX_TIME_S),
            ("random_yaw_deg", self.random_yaw_deg, -MAX_RANDOM_YAW_DEG, MAX_RANDOM_YAW_DEG),
            ("random_scale", self.random_scale, 0.0, MAX_PUSH_FORCE_N),
        )
        for name, interval, low, high in ranges:
            _check_interval(interval, f"push {name}", low, high)
        if self.random_scale and max(self.random_scale) * math.hypot(*self.force_N) > (
            MAX_PUSH_FORCE_N
        ):
            raise ConfigError(
                f"push force_N {self.force_N} times random_scale {self.random_scale} is over "
                f"{MAX_PUSH_FORCE_N:g} N in magnitude"
            )


def _check_interval(interval: Sequence[float], name: str, low: float, high: float) -> None:
    if not interval:
        return
    if len(interval) != 2:
        raise ConfigError(f"{name}: need [low, high], got {len(interval)} values")
    for value in interval:
        check_number(value, name, low, high)
    if interval[0] > interval[1]:
        raise ConfigError(f"{name}: need low <= high, got {list(interval)}")


class BaseForceSchedule(LeafSystem):
    """Applies scheduled forces to one body; overlapping intervals add up.

    Each push's start and force are numeric parameters of the context; `SetSeed` draws
    those of random pushes (`PushConfig.random_*`), so one diagram serves episodes pushed
    at different moments, in different directions.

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
        # Per push: start_s, force x, y, z.
        self._push_index = [
            self.DeclareNumericParameter(BasicVector([p.start_s, *map(float, p.force_N)]))
            for p in self._intervals
        ]
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce_[float]()]),
            self.CalcAppliedSpatialForce,
        )

    def SetSeed(self, context: Context, seed: int) -> None:
        rng = np.random.default_rng([seed, 0x9057])
        for interval, index in zip(self._intervals, self._push_index, strict=True):
            if interval.is_random:
                start_s, force = interval.drawn(rng)
                context.get_mutable_numeric_parameter(index).SetFromVector([start_s, *force])

    def pushes(self, context: Context) -> list[tuple[float, float, np.ndarray]]:
        """This episode's pushes as (start_s, duration_s, force_N)."""
        result = []
        for interval, index in zip(self._intervals, self._push_index, strict=True):
            values = context.get_numeric_parameter(index).CopyToVector()
            result.append((float(values[0]), interval.duration_s, values[1:]))
        return result

    def force_at(self, context: Context, time: float) -> np.ndarray:
        """The total force (N, world frame) applied at `time` in this episode."""
        total = np.zeros(3)
        for start_s, duration_s, force in self.pushes(context):
            if start_s <= time < start_s + duration_s:
                total += force
        return total

    def CalcAppliedSpatialForce(self, context: Context, output: AbstractValue) -> None:
        applied = ExternallyAppliedSpatialForce_[float]()
        applied.body_index = self._body_index
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(np.zeros(3), self.force_at(context, context.get_time()))
        output.set_value([applied])


def AddPushes(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    pushes: Sequence[PushConfig],
    *,
    robot: RobotDescription | None = None,
) -> BaseForceSchedule:
    """Adds the pushes on the robot's base (default: SpotMicro's) as the system "push",
    wired to the plant."""
    robot = robot if robot is not None else robot_description()
    base = plant.GetBodyByName(robot.base_body)
    schedule = builder.AddNamedSystem("push", BaseForceSchedule(base.index(), pushes))
    builder.Connect(schedule.get_output_port(), plant.get_applied_spatial_force_input_port())
    return schedule
