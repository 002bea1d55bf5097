"""The default robot, SpotMicro, by the names the project has always used.

What is particular to a robot lives in its description (`drake_metaloco.robots`: one
module per robot, each a `RobotDescription`); this module gives the SpotMicro's under
module-level names (`JOINT_NAMES`, `action_limits()`, …) for the code and notebooks that
work with the default robot. Code that serves any robot takes a `RobotDescription`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from drake_metaloco.robots import (
    DEFAULT_ROBOT,
    RobotDescription,
    mirrored_name,
    robot_description,
    robot_names,
)
from drake_metaloco.robots.spotmicro import (
    ACTION_HALF_RANGE,
    BASE_BODY_NAME,
    BASE_MASS,
    BODY_HEIGHT,
    BODY_LENGTH,
    BODY_WIDTH,
    EFFORT_LIMIT,
    FOOT_RADIUS,
    GEAR_RATIO,
    HIP_OFFSET,
    HIP_SPACING_LENGTH,
    HIP_SPACING_WIDTH,
    JOINT_TYPES,
    LEG_NAMES,
    LOWER_LEG_LENGTH,
    LOWER_LEG_MASS,
    MODEL_INSTANCE_NAME,
    MODEL_PACKAGE_NAME,
    MODEL_URL,
    NOMINAL_LEG_POSE,
    POSITION_LOWER_LIMITS,
    POSITION_UPPER_LIMITS,
    ROTOR_INERTIA,
    SHOULDER_MASS,
    UPPER_LEG_LENGTH,
    UPPER_LEG_MASS,
    VELOCITY_LIMIT,
    WALKING_BASE_HEIGHT_M,
    lower_leg_body_name,
    standing_base_height,
    total_mass,
)
from drake_metaloco.robots.spotmicro import DESCRIPTION as SPOTMICRO

__all__ = [  # the SpotMicro's numbers, importable from here as they always were
    "ACTION_HALF_RANGE",
    "BASE_BODY_NAME",
    "BASE_MASS",
    "BODY_HEIGHT",
    "BODY_LENGTH",
    "BODY_WIDTH",
    "DEFAULT_ROBOT",
    "EFFORT_LIMIT",
    "FOOT_RADIUS",
    "GEAR_RATIO",
    "HIP_OFFSET",
    "HIP_SPACING_LENGTH",
    "HIP_SPACING_WIDTH",
    "JOINT_NAMES",
    "JOINT_TYPES",
    "LEG_NAMES",
    "LOWER_LEG_LENGTH",
    "LOWER_LEG_MASS",
    "MODEL_INSTANCE_NAME",
    "MODEL_PACKAGE_NAME",
    "MODEL_URL",
    "NOMINAL_LEG_POSE",
    "NUM_JOINTS",
    "POSITION_LOWER_LIMITS",
    "POSITION_UPPER_LIMITS",
    "ROTOR_INERTIA",
    "SHOULDER_MASS",
    "SPOTMICRO",
    "UPPER_LEG_LENGTH",
    "UPPER_LEG_MASS",
    "VELOCITY_LIMIT",
    "WALKING_BASE_HEIGHT_M",
    "JointPdGains",
    "RobotDescription",
    "lower_leg_body_name",
    "mirrored_name",
    "robot_description",
    "robot_names",
    "standing_base_height",
    "total_mass",
]

JOINT_NAMES: tuple[str, ...] = SPOTMICRO.joint_names
NUM_JOINTS = SPOTMICRO.num_joints


@dataclasses.dataclass(frozen=True)
class JointPdGains:
    """Joint PD gains per joint type (N·m/rad and N·m·s/rad): the SpotMicro's."""

    kp: tuple[float, ...] = SPOTMICRO.pd_kp
    kd: tuple[float, ...] = SPOTMICRO.pd_kd

    def per_joint(self) -> tuple[np.ndarray, np.ndarray]:
        return SPOTMICRO.per_joint(self.kp), SPOTMICRO.per_joint(self.kd)


def models_directory() -> Path:
    """The directory holding `package.xml` and `spotmicro.sdf`, installed or not."""
    return Path(str(resources.files("drake_metaloco.models")))


def package_xml_path() -> Path:
    return models_directory() / "package.xml"


def nominal_joint_positions() -> np.ndarray:
    return SPOTMICRO.nominal_joint_positions()


def action_lower_limits(
    half_range: Sequence[float] | None = None, center: Sequence[float] | None = None
) -> np.ndarray:
    """The lowest joint targets: `center` (default the nominal pose) minus `half_range`
    (default `ACTION_HALF_RANGE`) per (hip roll, hip pitch, knee), never below the joint
    limits."""
    return SPOTMICRO.action_limits(half_range, center)[0]


def action_upper_limits(
    half_range: Sequence[float] | None = None, center: Sequence[float] | None = None
) -> np.ndarray:
    """The highest joint targets; see `action_lower_limits`."""
    return SPOTMICRO.action_limits(half_range, center)[1]


def action_limits(
    half_range: Sequence[float] | None = None, center: Sequence[float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper): see `action_lower_limits`."""
    return SPOTMICRO.action_limits(half_range, center)


def joint_position_lower_limits() -> np.ndarray:
    return SPOTMICRO.joint_position_lower_limits()


def joint_position_upper_limits() -> np.ndarray:
    return SPOTMICRO.joint_position_upper_limits()


def mirrored_joint_positions(joint_positions: Sequence[float]) -> np.ndarray:
    """Joint angles (or velocities) of the mirror-image pose: legs swapped left for right,
    hip roll (axis x) negated, hip pitch and knee (axis y) kept."""
    return SPOTMICRO.mirrored_joint_positions(joint_positions)


def joint_type(joint_name: str) -> str:
    """The joint type ("hip_roll", "hip_pitch" or "knee") of a joint name."""
    return SPOTMICRO.joint_type(joint_name)


def leg_of(joint_name: str) -> str:
    return SPOTMICRO.leg_of(joint_name)
