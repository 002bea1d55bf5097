"""A blocked motor: a joint frozen at an angle over an interval."""

from __future__ import annotations

import math

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from drake_metaloco import robot


class MotorFault(LeafSystem):
    """Freezes one joint at `angle_rad` during [start_s, end_s), whatever the PD commands.

    At `start_s` the joint is set to `angle_rad` (or kept where it is when None) with zero
    rate and locked; the plant then ignores its actuator. At `end_s` it is unlocked.

    .. pydrake_system::

        name: MotorFault
        output_ports:
        - locked

    Args:
        plant: the SpotMicro plant.
        joint_name: one of `robot.JOINT_NAMES`.
        angle_rad: the blocked angle, inside the joint's limits, or None.
        start_s, end_s: when the motor is blocked.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        joint_name: str,
        angle_rad: float | None,
        start_s: float = 0.0,
        end_s: float = math.inf,
    ) -> None:
        super().__init__()
        if joint_name not in robot.JOINT_NAMES:
            raise ValueError(
                f"unknown joint {joint_name!r}; valid joints: {', '.join(robot.JOINT_NAMES)}"
            )
        joint_type = robot.joint_type(joint_name)
        lower, upper = (
            robot.POSITION_LOWER_LIMITS[joint_type],
            robot.POSITION_UPPER_LIMITS[joint_type],
        )
        if angle_rad is not None and not lower <= angle_rad <= upper:
            raise ValueError(
                f"blocked angle {angle_rad} rad of {joint_name} is outside its limits "
                f"[{lower}, {upper}]"
            )
        if end_s <= start_s:
            raise ValueError(f"motor fault of {joint_name}: end_s must be after start_s")
        self._plant = plant
        self._joint = plant.GetJointByName(joint_name)
        self._angle_rad = angle_rad
        self._start_s = start_s
        self._end_s = end_s
        self.DeclareVectorOutputPort("locked", 1, self.CalcLocked)

    def locked_at(self, time: float) -> bool:
        return self._start_s <= time < self._end_s

    def CalcLocked(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self.locked_at(context.get_time())))

    def ApplyToContext(self, root_context: Context) -> None:
        plant_context = self._plant.GetMyMutableContextFromRoot(root_context)
        should_lock = self.locked_at(root_context.get_time())
        if should_lock and not self._joint.is_locked(plant_context):
            if self._angle_rad is not None:
                self._joint.set_angle(plant_context, self._angle_rad)
            self._joint.set_angular_rate(plant_context, 0.0)
            self._joint.Lock(plant_context)
        elif not should_lock and self._joint.is_locked(plant_context):
            self._joint.Unlock(plant_context)
