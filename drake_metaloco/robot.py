"""SpotMicro: model files, joint names, nominal pose and limits (the one source of truth).

Every number here comes from the real robot; `models/README.md` gives the sources.
The joint order below is the order of the actuators, of the PD's output, of the
controllers' actions and of the joint part of the observation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

MODEL_PACKAGE_NAME = "drake_metaloco"
MODEL_URL = f"package://{MODEL_PACKAGE_NAME}/spotmicro.sdf"
MODEL_INSTANCE_NAME = "spotmicro"
BASE_BODY_NAME = "base"

LEG_NAMES: tuple[str, ...] = ("front_left", "front_right", "rear_left", "rear_right")
JOINT_TYPES: tuple[str, ...] = ("hip_roll", "hip_pitch", "knee")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{joint}" for leg in LEG_NAMES for joint in JOINT_TYPES)
NUM_JOINTS = len(JOINT_NAMES)

# Masses (kg) from the SpotMicro_team URDF; total 2.323 kg.
BASE_MASS = 0.925
SHOULDER_MASS = 0.102
UPPER_LEG_MASS = 0.208
LOWER_LEG_MASS = 0.0396

# Geometry (m) from mike4192/spotMicro's kinematics config.
BODY_LENGTH = 0.24
BODY_WIDTH = 0.078
BODY_HEIGHT = 0.05
HIP_SPACING_LENGTH = 0.186  # front to rear hip-roll axis
HIP_SPACING_WIDTH = 0.078  # left to right hip-roll axis
HIP_OFFSET = 0.055  # hip roll axis to hip pitch axis, sideways
UPPER_LEG_LENGTH = 0.1075
LOWER_LEG_LENGTH = 0.130
FOOT_RADIUS = 0.012

# Joint limits (rad) from the SpotMicro_team URDF, per joint type.
POSITION_LOWER_LIMITS = {"hip_roll": -0.548, "hip_pitch": -2.666, "knee": -2.59}
POSITION_UPPER_LIMITS = {"hip_roll": 0.548, "hip_pitch": 1.548, "knee": 0.1}
EFFORT_LIMIT = 3.0  # N·m
VELOCITY_LIMIT = 8.0  # rad/s

# Hobby-servo gearbox: reflected inertia rotor_inertia * gear_ratio**2 = 1e-3 kg·m².
# It keeps a 250 Hz PD with Kd 0.3 stable on these light links (Kd·dt/I < 2).
ROTOR_INERTIA = 2.5e-8
GEAR_RATIO = 200.0

# Nominal standing pose per leg (hip roll, hip pitch, knee). With these leg lengths the
# authors' (0, 0.6, -1.0) stands 0.22 m high; this pose puts each foot under its hip
# at about 0.18 m.
NOMINAL_LEG_POSE = (0.0, 0.9, -1.6)
# The base height the walking reward targets (the experts' `height_target`), just
# below the nominal pose's standing height, `standing_base_height()` = 0.178 m.
WALKING_BASE_HEIGHT_M = 0.175
# Action box per leg, nominal ± (0.1, 0.2, 0.2) rad as in the authors' code.
ACTION_HALF_RANGE = (0.1, 0.2, 0.2)


@dataclasses.dataclass(frozen=True)
class JointPdGains:
    """Joint PD gains per joint type (N·m/rad and N·m·s/rad)."""

    kp: tuple[float, float, float] = (15.0, 20.0, 20.0)
    kd: tuple[float, float, float] = (0.3, 0.3, 0.3)

    def per_joint(self) -> tuple[np.ndarray, np.ndarray]:
        return np.tile(self.kp, len(LEG_NAMES)), np.tile(self.kd, len(LEG_NAMES))


def models_directory() -> Path:
    """The directory holding `package.xml` and `spotmicro.sdf`, installed or not."""
    return Path(str(resources.files("drake_metaloco.models")))


def package_xml_path() -> Path:
    return models_directory() / "package.xml"


def nominal_joint_positions() -> np.ndarray:
    return np.tile(NOMINAL_LEG_POSE, len(LEG_NAMES)).astype(float)


def action_lower_limits(
    half_range: Sequence[float] | None = None, center: Sequence[float] | None = None
) -> np.ndarray:
    """The lowest joint targets: `center` (default the nominal pose) minus `half_range`
    (default `ACTION_HALF_RANGE`) per (hip roll, hip pitch, knee), never below the joint
    limits."""
    box = np.tile(ACTION_HALF_RANGE if half_range is None else half_range, len(LEG_NAMES))
    return np.maximum(_action_center(center) - box, joint_position_lower_limits())


def action_upper_limits(
    half_range: Sequence[float] | None = None, center: Sequence[float] | None = None
) -> np.ndarray:
    """The highest joint targets; see `action_lower_limits`."""
    box = np.tile(ACTION_HALF_RANGE if half_range is None else half_range, len(LEG_NAMES))
    return np.minimum(_action_center(center) + box, joint_position_upper_limits())


def action_limits(
    half_range: Sequence[float] | None = None, center: Sequence[float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper): see `action_lower_limits`."""
    return action_lower_limits(half_range, center), action_upper_limits(half_range, center)


def _action_center(center: Sequence[float] | None) -> np.ndarray:
    if center is None:
        return nominal_joint_positions()
    center = np.asarray(center, dtype=float)
    if center.shape != (NUM_JOINTS,):
        raise ValueError(f"an action box centre needs {NUM_JOINTS} angles, got {center.shape}")
    return center


def joint_position_lower_limits() -> np.ndarray:
    return np.array([POSITION_LOWER_LIMITS[joint_type(name)] for name in JOINT_NAMES])


def joint_position_upper_limits() -> np.ndarray:
    return np.array([POSITION_UPPER_LIMITS[joint_type(name)] for name in JOINT_NAMES])


def mirrored_name(name: str) -> str:
    """The name of the entry mirrored across the sagittal plane: left and right swapped."""
    for side, other in (("_left", "_right"), ("_right", "_left")):
        if side in name:
            return name.replace(side, other)
    return name


def mirrored_joint_positions(joint_positions: Sequence[float]) -> np.ndarray:
    """Joint angles (or velocities) of the mirror-image pose: legs swapped left for right,
    hip roll (axis x) negated, hip pitch and knee (axis y) kept."""
    values = np.asarray(joint_positions, dtype=float)
    if values.shape[-1] != NUM_JOINTS:
        raise ValueError(f"expected {NUM_JOINTS} joint values, got shape {values.shape}")
    source = [JOINT_NAMES.index(mirrored_name(name)) for name in JOINT_NAMES]
    signs = np.array([-1.0 if joint_type(name) == "hip_roll" else 1.0 for name in JOINT_NAMES])
    return values[..., source] * signs


def joint_type(joint_name: str) -> str:
    """The joint type ("hip_roll", "hip_pitch" or "knee") of a joint name."""
    for candidate in JOINT_TYPES:
        if joint_name.endswith(candidate):
            return candidate
    raise ValueError(f"unknown joint {joint_name!r}; valid joints: {', '.join(JOINT_NAMES)}")


def leg_of(joint_name: str) -> str:
    return joint_name[: -len(joint_type(joint_name)) - 1]


def lower_leg_body_name(leg: str) -> str:
    if leg not in LEG_NAMES:
        raise ValueError(f"unknown leg {leg!r}; valid legs: {', '.join(LEG_NAMES)}")
    return f"{leg}_lower_leg"


def total_mass() -> float:
    return BASE_MASS + len(LEG_NAMES) * (SHOULDER_MASS + UPPER_LEG_MASS + LOWER_LEG_MASS)


def standing_base_height(leg_pose: tuple[float, float, float] = NOMINAL_LEG_POSE) -> float:
    """Base height (m) at which the feet of a leg pose just touch flat ground."""
    _, hip_pitch, knee = leg_pose
    return float(
        UPPER_LEG_LENGTH * np.cos(hip_pitch)
        + LOWER_LEG_LENGTH * np.cos(hip_pitch + knee)
        + FOOT_RADIUS
    )
