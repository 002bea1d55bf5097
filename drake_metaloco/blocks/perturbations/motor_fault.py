"""A blocked motor: a joint frozen at an angle over an interval."""

# No `from __future__ import annotations`: yaml_load_typed needs MotorFaultConfig's real types.
import dataclasses
import math
from typing import Optional

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem

from drake_metaloco.blocks.schedule import MAX_TIME_S, ConfigError, check_number
from drake_metaloco.robots import RobotDescription, robot_description


@dataclasses.dataclass
class MotorFaultConfig:
    """A joint blocked at `angle_rad` (None: where it is) during [start_s, end_s).

    `joint` is the project's name of the joint, `<leg>_<joint type>`, for every robot.
    """

    joint: str = "front_right_hip_pitch"
    angle_rad: Optional[float] = None  # noqa: UP045 (yaml_load_typed)
    start_s: float = 0.0
    end_s: float = math.inf

    def validate(self, robot: RobotDescription | None = None) -> None:
        """Raises ConfigError naming the first impossible value and its valid range, for
        `robot`'s joints (default: SpotMicro's)."""
        robot = robot if robot is not None else robot_description()
        if self.joint not in robot.joint_names:
            raise ConfigError(
                f"unknown joint {self.joint!r}; valid joints: {', '.join(robot.joint_names)}"
            )
        index = robot.joint_index(self.joint)
        lower = robot.joint_position_lower_limits()[index]
        upper = robot.joint_position_upper_limits()[index]
        if self.angle_rad is not None:
            check_number(self.angle_rad, f"blocked angle of {self.joint}", lower, upper)
        check_number(self.start_s, f"motor fault of {self.joint}: start_s", 0.0, MAX_TIME_S)
        if not self.end_s > self.start_s:
            raise ConfigError(f"motor fault of {self.joint}: end_s must be after start_s")


class MotorFault(LeafSystem):
    """Freezes one joint at `angle_rad` during [start_s, end_s), whatever the PD commands.

    At `start_s` the joint is set to `angle_rad` (or kept where it is when None) with zero
    rate and locked; the plant then ignores its actuator. At `end_s` it is unlocked. It
    has no ports: it changes the plant's context between steps (`ApplyToContext`).

    .. pydrake_system::

        name: MotorFault

    Args:
        plant: the robot's plant.
        joint_name: one of the robot's `joint_names`.
        angle_rad: the blocked angle, inside the joint's limits, or None.
        start_s: when the motor is blocked.
        end_s: when it is free again.
        robot: the robot's description (default: SpotMicro).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        joint_name: str,
        angle_rad: float | None,
        start_s: float = 0.0,
        end_s: float = math.inf,
        *,
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__()
        robot = robot if robot is not None else robot_description()
        MotorFaultConfig(joint_name, angle_rad, start_s, end_s).validate(robot)
        self._plant = plant
        self._joint = plant.GetJointByName(robot.model_joint_name(joint_name))
        self._angle_rad = angle_rad
        self._start_s = start_s
        self._end_s = end_s

    def locked_at(self, time: float) -> bool:
        return self._start_s <= time < self._end_s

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


def AddMotorFault(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    config: MotorFaultConfig,
    *,
    robot: RobotDescription | None = None,
) -> MotorFault:
    """Adds the fault of `config` as the system "motor_fault_<joint>"."""
    return builder.AddNamedSystem(
        f"motor_fault_{config.joint}",
        MotorFault(
            plant, config.joint, config.angle_rad, config.start_s, config.end_s, robot=robot
        ),
    )
