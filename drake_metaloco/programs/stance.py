"""Nominal stances for three legs, derived from the plant's kinematics.

With the feet under the hips (`robot.NOMINAL_LEG_POSE`) the centre of mass lies inside
the support triangle when a front lower leg is missing and *outside* it when a rear one
is (`python -m drake_metaloco.stance` prints both margins). A three-legged stance is found here
by a small optimisation over the 12 joint angles, with the base level at a given height:
maximise the distance of the centre of mass (projected on the ground) from the nearest
edge of the triangle of the three remaining feet, every remaining foot on the ground.

    python -m drake_metaloco.stance --leg rear_left

The MPC's action box is then centred on that stance (`MpcConfig.nominal_joint_positions`)
instead of the four-legged pose; its half-widths stay the authors'.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from functools import cache

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from scipy.optimize import minimize

from drake_metaloco import robot
from drake_metaloco.programs.cli import ProgramParser

# How far each joint may move from the four-legged nominal pose in the search, per
# (hip roll, hip pitch, knee): 1.5× the action box. Wider (0.4, 0.6, 0.6) gains margin
# (98 against 61 mm without the front-right leg) with the legs splayed near full stretch.
DEFAULT_SEARCH_HALF_RANGE = (0.15, 0.3, 0.3)
DEFAULT_BASE_HEIGHT_M = robot.WALKING_BASE_HEIGHT_M
# The foot sphere's centre in the lower-leg frame (models/spotmicro.sdf).
_FOOT_CENTER_IN_LOWER_LEG = np.array([0.0, 0.0, -robot.LOWER_LEG_LENGTH])
_AMPUTATED_MASS_KG = 1e-5  # as the Amputation block leaves it


@dataclasses.dataclass(frozen=True)
class ThreeLegStance:
    """A standing pose with one lower leg missing.

    Attributes:
        missing_leg: the amputated leg.
        joint_positions: the 12 joint angles (rad), in `robot.JOINT_NAMES` order.
        base_height_m: the level base's height at which the three feet touch the ground.
        margin_m: distance of the ground projection of the centre of mass from the
            nearest edge of the support triangle (positive: inside).
        center_of_mass_xy: that projection, in the base's horizontal frame (m).
        feet_xy: the three feet's ground positions, (3, 2), in `robot.LEG_NAMES` order.
    """

    missing_leg: str
    joint_positions: np.ndarray
    base_height_m: float
    margin_m: float
    center_of_mass_xy: np.ndarray
    feet_xy: np.ndarray


class _Kinematics:
    """The SpotMicro's centre of mass and feet for a level base, one lower leg massless."""

    def __init__(self, missing_leg: str) -> None:
        robot.lower_leg_body_name(missing_leg)  # validates the leg
        self.plant = MultibodyPlant(0.0)
        parser = Parser(self.plant)
        parser.package_map().AddPackageXml(str(robot.package_xml_path()))
        parser.AddModels(url=robot.MODEL_URL)
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.base = self.plant.GetBodyByName(robot.BASE_BODY_NAME)
        self.plant.GetBodyByName(
            robot.lower_leg_body_name(missing_leg)
        ).SetSpatialInertiaInBodyFrame(
            self.context, SpatialInertia.SolidSphereWithMass(_AMPUTATED_MASS_KG, 0.005)
        )
        self.joints = [self.plant.GetJointByName(name) for name in robot.JOINT_NAMES]
        self.lower_legs = [
            self.plant.GetBodyByName(robot.lower_leg_body_name(leg)) for leg in robot.LEG_NAMES
        ]

    def set(self, joint_positions: np.ndarray, base_height: float) -> None:
        self.plant.SetFreeBodyPose(self.context, self.base, RigidTransform([0, 0, base_height]))
        for joint, angle in zip(self.joints, joint_positions, strict=True):
            joint.set_angle(self.context, float(angle))

    def feet(self) -> np.ndarray:
        """The four foot-sphere centres in the world, (4, 3)."""
        world = self.plant.world_frame()
        return np.array(
            [
                self.plant.CalcPointsPositions(
                    self.context, body.body_frame(), _FOOT_CENTER_IN_LOWER_LEG, world
                ).ravel()
                for body in self.lower_legs
            ]
        )

    def center_of_mass(self) -> np.ndarray:
        return self.plant.CalcCenterOfMassPositionInWorld(self.context)


def support_margin(point: np.ndarray, triangle: np.ndarray) -> float:
    """Signed distance of a 2-D point from the nearest edge of a triangle (inside > 0)."""
    triangle = np.asarray(triangle, dtype=float)
    centroid = triangle.mean(axis=0)
    distances = []
    for i in range(3):
        a, b = triangle[i], triangle[(i + 1) % 3]
        edge = b - a
        normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
        if np.dot(centroid - a, normal) < 0:  # point the normal inwards
            normal = -normal
        distances.append(float(np.dot(np.asarray(point) - a, normal)))
    return min(distances)


def evaluate_stance(
    missing_leg: str, joint_positions: Sequence[float], base_height: float
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(margin, centre of mass xy, the three feet's xy, all four feet's heights) of a pose."""
    kinematics = _kinematics(missing_leg)
    kinematics.set(np.asarray(joint_positions, dtype=float), base_height)
    feet = kinematics.feet()
    remaining = [i for i, leg in enumerate(robot.LEG_NAMES) if leg != missing_leg]
    com = kinematics.center_of_mass()[:2]
    triangle = feet[remaining, :2]
    return support_margin(com, triangle), com, triangle, feet[:, 2]


@cache
def _kinematics(missing_leg: str) -> _Kinematics:
    return _Kinematics(missing_leg)


def optimize_three_leg_stance(
    missing_leg: str,
    *,
    base_height: float = DEFAULT_BASE_HEIGHT_M,
    search_half_range: Sequence[float] = DEFAULT_SEARCH_HALF_RANGE,
    regularization: float = 1e-3,
) -> ThreeLegStance:
    """The stance that maximises the support margin with `missing_leg`'s lower leg gone.

    The base is level at `base_height`; each of the three remaining feet touches the
    ground (an equality constraint on its height); each joint stays within
    `search_half_range` of the nominal pose and within its limits. A small penalty on
    the distance from the nominal pose picks, among near-equal margins, the pose
    closest to the four-legged one.
    """
    robot.lower_leg_body_name(missing_leg)
    nominal = robot.nominal_joint_positions()
    half = np.tile(np.asarray(search_half_range, dtype=float), len(robot.LEG_NAMES))
    lower = np.maximum(nominal - half, robot.joint_position_lower_limits())
    upper = np.minimum(nominal + half, robot.joint_position_upper_limits())
    remaining = [i for i, leg in enumerate(robot.LEG_NAMES) if leg != missing_leg]

    # Variables: 12 joint angles and the margin t; maximise t.
    def objective(x: np.ndarray) -> float:
        return -x[-1] + regularization * float(np.sum((x[:-1] - nominal) ** 2))

    def edge_slack(x: np.ndarray) -> np.ndarray:
        margin, *_ = evaluate_stance(missing_leg, x[:-1], base_height)
        return np.array([margin - x[-1]])

    def foot_heights(x: np.ndarray) -> np.ndarray:
        *_, heights = evaluate_stance(missing_leg, x[:-1], base_height)
        return heights[remaining] - robot.FOOT_RADIUS

    start = np.concatenate([_feet_down(nominal, missing_leg, base_height), [0.0]])
    result = minimize(
        objective,
        start,
        method="SLSQP",
        bounds=[*zip(lower, upper, strict=True), (-0.2, 0.2)],
        constraints=[
            {"type": "ineq", "fun": edge_slack},
            {"type": "eq", "fun": foot_heights},
        ],
        options={"maxiter": 300, "ftol": 1e-10},
    )
    joint_positions = np.clip(result.x[:-1], lower, upper)
    margin, com, triangle, heights = evaluate_stance(missing_leg, joint_positions, base_height)
    if not result.success or np.max(np.abs(heights[remaining] - robot.FOOT_RADIUS)) > 1e-4:
        raise RuntimeError(f"stance optimisation for {missing_leg} failed: {result.message}")
    return ThreeLegStance(
        missing_leg=missing_leg,
        joint_positions=joint_positions,
        base_height_m=base_height,
        margin_m=margin,
        center_of_mass_xy=com,
        feet_xy=triangle,
    )


def _feet_down(joint_positions: np.ndarray, missing_leg: str, base_height: float) -> np.ndarray:
    """The nominal pose with each remaining leg's hip pitch and knee set so that its foot
    touches the ground under the hip at `base_height` (a feasible start)."""
    positions = joint_positions.copy()
    leg_height = base_height - robot.FOOT_RADIUS
    upper, lower = robot.UPPER_LEG_LENGTH, robot.LOWER_LEG_LENGTH
    # Foot straight under the hip: planar two-link inverse kinematics, knee bent back.
    cos_knee = (leg_height**2 - upper**2 - lower**2) / (2 * upper * lower)
    knee = -float(np.arccos(np.clip(cos_knee, -1.0, 1.0)))
    hip = -float(np.arctan2(lower * np.sin(knee), upper + lower * np.cos(knee)))
    for i, leg in enumerate(robot.LEG_NAMES):
        if leg != missing_leg:
            positions[3 * i + 1 : 3 * i + 3] = (hip, knee)
    return positions


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(module=__name__, description=__doc__.split("\n\n")[0])
    parser.add_argument("--leg", required=True, help=", ".join(robot.LEG_NAMES))
    args = parser.parse_args(argv)
    if args.leg not in robot.LEG_NAMES:
        print(
            f"error: unknown leg {args.leg!r}; valid legs: {', '.join(robot.LEG_NAMES)}",
            file=sys.stderr,
        )
        return 2
    nominal_margin, *_ = evaluate_stance(
        args.leg,
        _feet_down(robot.nominal_joint_positions(), args.leg, DEFAULT_BASE_HEIGHT_M),
        DEFAULT_BASE_HEIGHT_M,
    )
    stance = optimize_three_leg_stance(args.leg)
    print(
        f"missing {args.leg}: margin {nominal_margin * 1e3:+.1f} mm at the nominal pose, "
        f"{stance.margin_m * 1e3:+.1f} mm at the optimised stance"
    )
    print("joint positions:", " ".join(f"{v:.4f}" for v in stance.joint_positions))
    return 0


if __name__ == "__main__":
    sys.exit(main())
