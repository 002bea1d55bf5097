"""SpotMicro: the numbers of the real robot and its description.

Every number here comes from the real robot; `models/README.md` gives the sources, and
`models/spotmicro.sdf` is generated from them (`drake_metaloco.models.make_spotmicro_sdf`).
"""

from __future__ import annotations

import numpy as np

from drake_metaloco.robots.description import LegDescription, RobotDescription

MODEL_PACKAGE_NAME = "drake_metaloco"
MODEL_URL = f"package://{MODEL_PACKAGE_NAME}/spotmicro.sdf"
MODEL_INSTANCE_NAME = "spotmicro"
BASE_BODY_NAME = "base"

LEG_NAMES: tuple[str, ...] = ("front_left", "front_right", "rear_left", "rear_right")
JOINT_TYPES: tuple[str, ...] = ("hip_roll", "hip_pitch", "knee")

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
# Joint PD gains per joint type (N·m/rad and N·m·s/rad).
PD_KP = (15.0, 20.0, 20.0)
PD_KD = (0.3, 0.3, 0.3)


def lower_leg_body_name(leg: str) -> str:
    if leg not in LEG_NAMES:
        raise ValueError(f"unknown leg {leg!r}; valid legs: {', '.join(LEG_NAMES)}")
    return f"{leg}_lower_leg"


def total_mass() -> float:
    return BASE_MASS + len(LEG_NAMES) * (SHOULDER_MASS + UPPER_LEG_MASS + LOWER_LEG_MASS)


def standing_base_height(leg_pose: tuple[float, float, float] = NOMINAL_LEG_POSE) -> float:
    """Base height (m) at which the feet of a leg pose just touch flat ground (the hip
    axes lie in the base's origin plane; the foot sphere sits at the lower leg's end)."""
    _, hip_pitch, knee = leg_pose
    return float(
        UPPER_LEG_LENGTH * np.cos(hip_pitch)
        + LOWER_LEG_LENGTH * np.cos(hip_pitch + knee)
        + FOOT_RADIUS
    )


DESCRIPTION = RobotDescription(
    name="spotmicro",
    model_url=MODEL_URL,
    model_packages=((MODEL_PACKAGE_NAME, "drake_metaloco.models"),),
    model_install_hint="",
    base_body=BASE_BODY_NAME,
    joint_types=JOINT_TYPES,
    legs=tuple(
        LegDescription(
            name=leg,
            model_joints=tuple(f"{leg}_{kind}" for kind in JOINT_TYPES),
            foot_body=lower_leg_body_name(leg),  # the foot sphere is on the lower leg
            lower_leg_bodies=(lower_leg_body_name(leg),),
        )
        for leg in LEG_NAMES
    ),
    nominal_leg_pose_rad=NOMINAL_LEG_POSE,
    walking_base_height_m=WALKING_BASE_HEIGHT_M,
    position_lower_limits_rad=tuple(POSITION_LOWER_LIMITS[kind] for kind in JOINT_TYPES),
    position_upper_limits_rad=tuple(POSITION_UPPER_LIMITS[kind] for kind in JOINT_TYPES),
    effort_limits_nm=(EFFORT_LIMIT,) * len(JOINT_TYPES),
    velocity_limits_rad_per_s=(VELOCITY_LIMIT,) * len(JOINT_TYPES),
    pd_kp=PD_KP,
    pd_kd=PD_KD,
    action_half_range_rad=ACTION_HALF_RANGE,
    # Hip roll turns about x: its angle changes sign in the mirror image (y -> -y).
    mirror_negated_joint_types=("hip_roll",),
    reflected_inertia_kg_m2=None,  # in the SDF: drake:rotor_inertia and drake:gear_ratio
    default_controller="expert:default",
)
