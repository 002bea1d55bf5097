"""What is particular to a robot, in one frozen dataclass: the robot seam.

A `RobotDescription` names the model file and the parts of it the project uses (base
body, each leg's joints, foot and lower leg), and holds the numbers that are the robot's:
nominal pose, walking height, joint limits, PD gains, effort and speed limits, action
box, the mirror's sign rule. What the model itself says (masses, lengths, the foot
spheres, hence the standing height) is read from the model. Every other module reads the
description; none names a robot's joints or bodies itself. (Both robots fall at the same
tilt, π/4, so the fall threshold is not a robot's: `learning.planning.reward.FALL_TILT`.)

The project names joints `<leg>_<joint type>` (e.g. `front_left_hip_pitch`) whatever the
model calls them: the observation's entries, a scenario's blocked motor and a stance use
these names, and `model_joint_name` maps them to the model's. Legs are
`{front,rear}_{left,right}`; a leg's mirror image swaps left and right.

The joint order (legs in `legs` order, each leg's joints in `joint_types` order) is the
order of the actuators, of the PD's output, of the controllers' actions and of the joint
part of the observation; it must be the model's actuator order (checked when the plant
is built). The description itself needs neither Drake nor the model file: what can be
checked without them is checked here, the rest by `drake_metaloco.blocks.plant`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

LEG_ENDS = ("front", "rear")
LEG_SIDES = ("left", "right")


class RobotDescriptionError(ValueError):
    """A robot description that cannot describe its model; the message names the part."""


@dataclasses.dataclass(frozen=True)
class LegDescription:
    """One leg: its joints, its foot and the parts an amputation removes.

    Args:
        name: `<end>_<side>`, e.g. "front_left".
        model_joints: the model's names of the leg's joints, one per joint type, in the
            robot's `joint_types` order (proximal first).
        foot_body: the model's body whose collision sphere is the foot.
        lower_leg_bodies: the model's bodies an amputation removes (the lower leg, and
            the foot's body where it is one of its own).
    """

    name: str
    model_joints: tuple[str, ...]
    foot_body: str
    lower_leg_bodies: tuple[str, ...]

    @property
    def end(self) -> str:
        return self.name.split("_")[0]

    @property
    def side(self) -> str:
        return self.name.split("_")[-1]


@dataclasses.dataclass(frozen=True)
class RobotDescription:
    """A legged robot as the project uses it. Per-joint-type tuples have one value per
    entry of `joint_types`, the same for every leg.

    Args:
        name: the robot's name, as scenarios and `--robot` give it.
        model_url: the model file, as a `package://` URL.
        model_packages: (Drake package name, Python package whose directory it is) for
            each package the URL and the model's meshes use.
        model_install_hint: how to install those Python packages, for the error when one
            is missing (empty: they come with this project).
        base_body: the model's floating base body.
        joint_types: the project's names of a leg's joints, proximal first.
        legs: the legs, in the model's actuator order.
        nominal_leg_pose_rad: the standing pose per joint type.
        walking_base_height_m: the base height the walking reward targets. (The standing
            height, at which the nominal pose's feet touch flat ground, is the model's:
            `drake_metaloco.blocks.plant.standing_base_height`.)
        position_lower_limits_rad: the joints' lower limits (the model's).
        position_upper_limits_rad: the joints' upper limits (the model's).
        effort_limits_nm: the PD's torque limit (the model's).
        velocity_limits_rad_per_s: the joints' speed limits (the model's).
        pd_kp: the joint PD's position gains (N·m/rad).
        pd_kd: the joint PD's velocity gains (N·m·s/rad).
        action_half_range_rad: the half-widths of the controllers' box of joint targets
            around the nominal pose.
        mirror_negated_joint_types: the joint types whose angle changes sign in the mirror
            image (those turning about the robot's x axis).
        reflected_inertia_kg_m2: the actuators' reflected rotor inertia, set on the plant;
            None keeps the model file's own.
        default_controller: the controller `simulate` runs on this robot when neither the
            command nor the scenario names one.
    """

    name: str
    model_url: str
    model_packages: tuple[tuple[str, str], ...]
    model_install_hint: str
    base_body: str
    joint_types: tuple[str, ...]
    legs: tuple[LegDescription, ...]
    nominal_leg_pose_rad: tuple[float, ...]
    walking_base_height_m: float
    position_lower_limits_rad: tuple[float, ...]
    position_upper_limits_rad: tuple[float, ...]
    effort_limits_nm: tuple[float, ...]
    velocity_limits_rad_per_s: tuple[float, ...]
    pd_kp: tuple[float, ...]
    pd_kd: tuple[float, ...]
    action_half_range_rad: tuple[float, ...]
    mirror_negated_joint_types: tuple[str, ...]
    reflected_inertia_kg_m2: tuple[float, ...] | None = None
    default_controller: str = "stand"

    def __post_init__(self) -> None:
        self._check_legs()
        self._check_joint_values()

    # -- checks ------------------------------------------------------------------------

    def _refuse(self, what: str) -> None:
        raise RobotDescriptionError(f"robot {self.name!r}: {what}")

    def _check_legs(self) -> None:
        if not self.legs:
            self._refuse("has no legs")
        names = [leg.name for leg in self.legs]
        if len(set(names)) != len(names):
            self._refuse(f"leg names must be distinct, got {', '.join(names)}")
        for leg in self.legs:
            end, _, side = leg.name.partition("_")
            if end not in LEG_ENDS or side not in LEG_SIDES:
                self._refuse(
                    f"leg {leg.name!r}: a leg is named <end>_<side>, end one of "
                    f"{', '.join(LEG_ENDS)}, side one of {', '.join(LEG_SIDES)}"
                )
            if len(leg.model_joints) != len(self.joint_types):
                self._refuse(
                    f"leg {leg.name!r} has {len(leg.model_joints)} joints "
                    f"({', '.join(leg.model_joints)}); a leg has one per joint type: "
                    f"{', '.join(self.joint_types)}"
                )
            if not leg.foot_body:
                self._refuse(f"leg {leg.name!r} has no foot (its foot_body is empty)")
            if not leg.lower_leg_bodies:
                self._refuse(f"leg {leg.name!r} has no lower leg (lower_leg_bodies is empty)")
            if mirrored_name(leg.name) not in names:
                self._refuse(f"leg {leg.name!r} has no mirror image {mirrored_name(leg.name)!r}")
        model_joints = self.model_joint_names
        if len(set(model_joints)) != len(model_joints):
            self._refuse("a model joint belongs to two legs")

    def _check_joint_values(self) -> None:
        per_type = {
            "nominal_leg_pose_rad": self.nominal_leg_pose_rad,
            "position_lower_limits_rad": self.position_lower_limits_rad,
            "position_upper_limits_rad": self.position_upper_limits_rad,
            "effort_limits_nm": self.effort_limits_nm,
            "velocity_limits_rad_per_s": self.velocity_limits_rad_per_s,
            "pd_kp": self.pd_kp,
            "pd_kd": self.pd_kd,
            "action_half_range_rad": self.action_half_range_rad,
        }
        if self.reflected_inertia_kg_m2 is not None:
            per_type["reflected_inertia_kg_m2"] = self.reflected_inertia_kg_m2
        for field_name, values in per_type.items():
            if len(values) != len(self.joint_types):
                self._refuse(
                    f"{field_name} needs one value per joint type "
                    f"({', '.join(self.joint_types)}), got {len(values)}"
                )
            if not all(math.isfinite(v) for v in values):
                self._refuse(f"{field_name} must be finite, got {values}")
        for field_name in ("effort_limits_nm", "velocity_limits_rad_per_s", "pd_kp"):
            if not all(v > 0 for v in per_type[field_name]):
                self._refuse(f"{field_name} must be positive, got {per_type[field_name]}")
        for kind, low, nominal, high in zip(
            self.joint_types,
            self.position_lower_limits_rad,
            self.nominal_leg_pose_rad,
            self.position_upper_limits_rad,
            strict=True,
        ):
            if not low <= nominal <= high:
                self._refuse(f"nominal {kind} angle {nominal} is outside [{low}, {high}]")
        unknown = set(self.mirror_negated_joint_types) - set(self.joint_types)
        if unknown:
            self._refuse(f"mirror_negated_joint_types names unknown types {sorted(unknown)}")
        if not 0 < self.walking_base_height_m < math.inf:
            self._refuse(
                f"walking_base_height_m must be positive, got {self.walking_base_height_m}"
            )

    # -- names ---------------------------------------------------------------------------

    @property
    def leg_names(self) -> tuple[str, ...]:
        return tuple(leg.name for leg in self.legs)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The project's joint names, in the joint order."""
        return tuple(f"{leg.name}_{kind}" for leg in self.legs for kind in self.joint_types)

    @property
    def model_joint_names(self) -> tuple[str, ...]:
        """The model's joint names, in the joint order."""
        return tuple(joint for leg in self.legs for joint in leg.model_joints)

    @property
    def num_joints(self) -> int:
        return len(self.legs) * len(self.joint_types)

    @property
    def joints_per_leg(self) -> int:
        return len(self.joint_types)

    @property
    def knee_indices(self) -> np.ndarray:
        """Where each leg's knee, its last joint, is in the joint order (the legs' order)."""
        return np.arange(len(self.legs)) * self.joints_per_leg + self.joints_per_leg - 1

    def model_joint_name(self, joint_name: str) -> str:
        """The model's name of the project's joint `joint_name`."""
        return self.model_joint_names[self.joint_index(joint_name)]

    def joint_index(self, joint_name: str) -> int:
        try:
            return self.joint_names.index(joint_name)
        except ValueError:
            raise ValueError(
                f"unknown joint {joint_name!r}; valid joints: {', '.join(self.joint_names)}"
            ) from None

    def joint_type(self, joint_name: str) -> str:
        """The joint type (e.g. "hip_roll") of a project joint name."""
        return self.joint_types[self.joint_index(joint_name) % self.joints_per_leg]

    def leg_of(self, joint_name: str) -> str:
        return self.leg_names[self.joint_index(joint_name) // self.joints_per_leg]

    def leg(self, name: str) -> LegDescription:
        for leg in self.legs:
            if leg.name == name:
                return leg
        raise ValueError(f"unknown leg {name!r}; valid legs: {', '.join(self.leg_names)}")

    def legs_counterclockwise_from(self, start: str) -> tuple[str, ...]:
        """The legs in the order met going counter-clockwise round the body seen from
        above, from `start` (e.g. front right, front left, rear left, rear right)."""
        self.leg(start)

        def angle(leg: LegDescription) -> float:
            x = 1.0 if leg.end == "front" else -1.0
            y = 1.0 if leg.side == "left" else -1.0
            return math.atan2(y, x)

        origin = angle(self.leg(start))
        return tuple(
            leg.name
            for leg in sorted(self.legs, key=lambda leg: (angle(leg) - origin) % (2 * math.pi))
        )

    # -- per-joint values ----------------------------------------------------------------

    def per_joint(self, values: Sequence[float]) -> np.ndarray:
        """A per-joint-type tuple laid out over every joint."""
        return np.tile(np.asarray(values, dtype=float), len(self.legs))

    def nominal_joint_positions(self) -> np.ndarray:
        return self.per_joint(self.nominal_leg_pose_rad)

    def spread_stance(
        self,
        hip_roll_out_rad: float,
        hip_pitch_out_rad: float,
        pose: Sequence[float] | None = None,
    ) -> np.ndarray:
        """`pose` (default the nominal one) with every foot moved away from the body's
        centre: each hip roll turned outward by `hip_roll_out_rad` and each hip pitch by
        `hip_pitch_out_rad`, front feet forward and rear feet back. A wider, longer and
        lower stance, which a push tips over less easily. The signs are those of joint axes
        along the base's +x (hip roll) and +y (hip pitch), as in both robots' models."""
        spread = self.nominal_joint_positions() if pose is None else np.array(pose, dtype=float)
        if spread.shape != (self.num_joints,):
            raise ValueError(f"a stance needs {self.num_joints} angles, got {spread.shape}")
        if not {"hip_roll", "hip_pitch"} <= set(self.joint_types):
            raise ValueError(
                f"robot {self.name!r}: spreading a stance needs the joint types hip_roll and "
                f"hip_pitch; its joint types: {', '.join(self.joint_types)}"
            )
        roll, pitch = self.joint_types.index("hip_roll"), self.joint_types.index("hip_pitch")
        for index, leg in enumerate(self.legs):
            first = index * self.joints_per_leg
            spread[first + roll] += hip_roll_out_rad if leg.side == "left" else -hip_roll_out_rad
            spread[first + pitch] += -hip_pitch_out_rad if leg.end == "front" else hip_pitch_out_rad
        return spread

    def joint_position_lower_limits(self) -> np.ndarray:
        return self.per_joint(self.position_lower_limits_rad)

    def joint_position_upper_limits(self) -> np.ndarray:
        return self.per_joint(self.position_upper_limits_rad)

    def joint_effort_limits(self) -> np.ndarray:
        return self.per_joint(self.effort_limits_nm)

    def pd_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(Kp, Kd) per joint."""
        return self.per_joint(self.pd_kp), self.per_joint(self.pd_kd)

    def action_limits(
        self, half_range: Sequence[float] | None = None, center: Sequence[float] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint targets: `center` (default the nominal pose) ∓ `half_range`
        (default `action_half_range_rad`) per joint type, never beyond the joint limits."""
        half = self.action_half_range_rad if half_range is None else tuple(half_range)
        if len(half) != self.joints_per_leg:
            raise ValueError(
                f"an action box needs {self.joints_per_leg} half-widths "
                f"({', '.join(self.joint_types)}), got {len(half)}"
            )
        box = self.per_joint(half)
        middle = self._action_center(center)
        return (
            np.maximum(middle - box, self.joint_position_lower_limits()),
            np.minimum(middle + box, self.joint_position_upper_limits()),
        )

    def _action_center(self, center: Sequence[float] | None) -> np.ndarray:
        if center is None:
            return self.nominal_joint_positions()
        center = np.asarray(center, dtype=float)
        if center.shape != (self.num_joints,):
            raise ValueError(
                f"an action box centre needs {self.num_joints} angles, got {center.shape}"
            )
        return center

    # -- the mirror image ----------------------------------------------------------------

    def mirror_negates(self, joint_name: str) -> bool:
        """Whether a joint's angle changes sign in the mirror image."""
        return self.joint_type(joint_name) in self.mirror_negated_joint_types

    def mirrored_joint_positions(self, joint_positions: Sequence[float]) -> np.ndarray:
        """Joint angles (or velocities) of the mirror-image pose: legs swapped left for
        right, the `mirror_negated_joint_types` negated."""
        values = np.asarray(joint_positions, dtype=float)
        if values.shape[-1] != self.num_joints:
            raise ValueError(f"expected {self.num_joints} joint values, got shape {values.shape}")
        names = self.joint_names
        source = [names.index(mirrored_name(name)) for name in names]
        signs = np.array([-1.0 if self.mirror_negates(name) else 1.0 for name in names])
        return values[..., source] * signs


def mirrored_name(name: str) -> str:
    """The name of the entry mirrored across the sagittal plane: left and right swapped."""
    for side, other in (("_left", "_right"), ("_right", "_left")):
        if side in name:
            return name.replace(side, other)
    return name
