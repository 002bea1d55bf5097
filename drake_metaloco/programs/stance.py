"""Stances derived from the plant's kinematics: the nominal one, and three-legged ones.

The nominal stance puts each foot under its hip-pitch axis with the knee bent a given
angle (`nominal_leg_pose`; `--nominal` prints it and the standing height for a robot).
With the feet under the hips the centre of mass lies inside the support triangle when a
front lower leg is missing and *outside* it when a rear one is (`python -m
drake_metaloco.stance` prints both margins). A three-legged stance is found here by a
small optimisation over the joint angles, with the base level at a given height:
maximise the distance of the centre of mass (projected on the ground) from the nearest
edge of the triangle of the three remaining feet, every remaining foot on the ground.

    python -m drake_metaloco.stance --leg rear_left
    python -m drake_metaloco.stance --robot NAME --nominal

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
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder
from scipy.optimize import brentq, minimize

from drake_metaloco.blocks.plant import add_robot_model, foot_spheres, standing_base_height
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.robots import RobotDescription, robot_description, robot_names

# How far each joint may move from the four-legged nominal pose in the search, per
# (hip roll, hip pitch, knee): 1.5× the action box. Wider (0.4, 0.6, 0.6) gains margin
# (98 against 61 mm without the front-right leg) with the legs splayed near full stretch.
DEFAULT_SEARCH_HALF_RANGE = (0.15, 0.3, 0.3)
#: The SpotMicro's; another robot's default is its `walking_base_height_m`.
DEFAULT_BASE_HEIGHT_M = robot_description().walking_base_height_m
_AMPUTATED_MASS_KG = 1e-5  # as the Amputation block leaves it


@dataclasses.dataclass(frozen=True)
class ThreeLegStance:
    """A standing pose with one lower leg missing.

    Attributes:
        missing_leg: the amputated leg.
        joint_positions: the joint angles (rad), in the robot's joint order.
        base_height_m: the level base's height at which the three feet touch the ground.
        margin_m: distance of the ground projection of the centre of mass from the
            nearest edge of the support triangle (positive: inside).
        center_of_mass_xy: that projection, in the base's horizontal frame (m).
        feet_xy: the three feet's ground positions, (3, 2), in the robot's leg order.
    """

    missing_leg: str
    joint_positions: np.ndarray
    base_height_m: float
    margin_m: float
    center_of_mass_xy: np.ndarray
    feet_xy: np.ndarray


class _Kinematics:
    """A robot's centre of mass and feet for a level base, one lower leg massless (none
    with `missing_leg` None)."""

    def __init__(self, robot: RobotDescription, missing_leg: str | None) -> None:
        self.robot = robot
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        add_robot_model(Parser(self.plant), robot)
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.base = self.plant.GetBodyByName(robot.base_body)
        if missing_leg is not None:
            for name in robot.leg(missing_leg).lower_leg_bodies:
                self.plant.GetBodyByName(name).SetSpatialInertiaInBodyFrame(
                    self.context, SpatialInertia.SolidSphereWithMass(_AMPUTATED_MASS_KG, 0.005)
                )
        self.joints = [self.plant.GetJointByName(name) for name in robot.model_joint_names]
        self.foot_bodies = [self.plant.GetBodyByName(leg.foot_body) for leg in robot.legs]
        spheres = foot_spheres(self.plant, self.scene_graph, robot)
        self.foot_centers = [center for center, _ in spheres]
        self.foot_radii = np.array([radius for _, radius in spheres])

    def set(self, joint_positions: np.ndarray, base_height: float) -> None:
        self.plant.SetFreeBodyPose(self.context, self.base, RigidTransform([0, 0, base_height]))
        for joint, angle in zip(self.joints, joint_positions, strict=True):
            joint.set_angle(self.context, float(angle))

    def feet(self) -> np.ndarray:
        """The foot-sphere centres in the world, one row per leg, (legs, 3)."""
        world = self.plant.world_frame()
        return np.array(
            [
                self.plant.CalcPointsPositions(
                    self.context, body.body_frame(), center, world
                ).ravel()
                for body, center in zip(self.foot_bodies, self.foot_centers, strict=True)
            ]
        )

    def hip_pitch_axes(self) -> np.ndarray:
        """Where each leg's second joint (the hip pitch) sits in the world, (legs, 3)."""
        return np.array(
            [
                self.joints[i * self.robot.joints_per_leg + 1]
                .frame_on_child()
                .CalcPoseInWorld(self.context)
                .translation()
                for i in range(len(self.robot.legs))
            ]
        )

    def leg_lengths(self) -> tuple[float, float]:
        """(hip pitch axis to knee axis, knee axis to foot centre) of the first leg (m)."""
        knee = self.joints[2].frame_on_child()
        foot = self.plant.CalcPointsPositions(
            self.context, self.foot_bodies[0].body_frame(), self.foot_centers[0], knee
        )
        hip = self.joints[1].frame_on_child()
        knee_in_hip = knee.CalcPose(self.context, hip).translation()
        return float(np.linalg.norm(knee_in_hip)), float(np.linalg.norm(foot))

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
    missing_leg: str,
    joint_positions: Sequence[float],
    base_height: float,
    robot: RobotDescription | None = None,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(margin, centre of mass xy, the three feet's xy, every foot's height above its
    sphere's radius) of a pose of `robot` (default: SpotMicro)."""
    robot = robot if robot is not None else robot_description()
    robot.leg(missing_leg)  # validates the leg
    kinematics = _kinematics(robot, missing_leg)
    kinematics.set(np.asarray(joint_positions, dtype=float), base_height)
    feet = kinematics.feet()
    remaining = [i for i, leg in enumerate(robot.leg_names) if leg != missing_leg]
    com = kinematics.center_of_mass()[:2]
    triangle = feet[remaining, :2]
    return support_margin(com, triangle), com, triangle, feet[:, 2] - kinematics.foot_radii


@cache
def _kinematics(robot: RobotDescription, missing_leg: str | None) -> _Kinematics:
    return _Kinematics(robot, missing_leg)


def nominal_leg_pose(robot: RobotDescription, knee_rad: float) -> tuple[float, float, float]:
    """(hip roll, hip pitch, knee) with the hip roll at 0, the knee at `knee_rad` and the
    hip pitch that puts the first leg's foot right under its hip-pitch axis, by the
    model's kinematics: the rule the SpotMicro's nominal pose follows."""
    kinematics = _kinematics(robot, None)
    positions = robot.nominal_joint_positions()

    def foot_ahead_m(hip_pitch: float) -> float:
        positions[1:3] = (hip_pitch, knee_rad)
        kinematics.set(positions, 1.0)
        return float(kinematics.feet()[0, 0] - kinematics.hip_pitch_axes()[0, 0])

    low, high = robot.position_lower_limits_rad[1], robot.position_upper_limits_rad[1]
    low, high = max(low, -np.pi / 2), min(high, np.pi / 2)  # the foot below the hip
    return (0.0, float(brentq(foot_ahead_m, low, high, xtol=1e-12)), float(knee_rad))


def nominal_standing_height(robot: RobotDescription) -> float:
    """The base height at which the robot's nominal pose stands, as the plant is built."""
    kinematics = _kinematics(robot, None)
    return standing_base_height(kinematics.plant, kinematics.scene_graph, robot)


def optimize_three_leg_stance(
    missing_leg: str,
    *,
    base_height: float | None = None,
    search_half_range: Sequence[float] = DEFAULT_SEARCH_HALF_RANGE,
    regularization: float = 1e-3,
    robot: RobotDescription | None = None,
) -> ThreeLegStance:
    """The stance of `robot` (default: SpotMicro) that maximises the support margin with
    `missing_leg`'s lower leg gone.

    The base is level at `base_height` (default: the robot's walking height); each of
    the three remaining feet touches the ground (an equality constraint on its height);
    each joint stays within `search_half_range` of the nominal pose and within its
    limits. A small penalty on the distance from the nominal pose picks, among
    near-equal margins, the pose closest to the four-legged one.
    """
    robot = robot if robot is not None else robot_description()
    robot.leg(missing_leg)  # validates the leg
    if base_height is None:
        base_height = robot.walking_base_height_m
    nominal = robot.nominal_joint_positions()
    half = robot.per_joint(search_half_range)
    lower = np.maximum(nominal - half, robot.joint_position_lower_limits())
    upper = np.minimum(nominal + half, robot.joint_position_upper_limits())
    remaining = [i for i, leg in enumerate(robot.leg_names) if leg != missing_leg]

    # Variables: the joint angles and the margin t; maximise t.
    def objective(x: np.ndarray) -> float:
        return -x[-1] + regularization * float(np.sum((x[:-1] - nominal) ** 2))

    def edge_slack(x: np.ndarray) -> np.ndarray:
        margin, *_ = evaluate_stance(missing_leg, x[:-1], base_height, robot)
        return np.array([margin - x[-1]])

    def foot_heights(x: np.ndarray) -> np.ndarray:
        *_, heights = evaluate_stance(missing_leg, x[:-1], base_height, robot)
        return heights[remaining]

    start = np.concatenate([_feet_down(nominal, missing_leg, base_height, robot), [0.0]])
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
    margin, com, triangle, heights = evaluate_stance(
        missing_leg, joint_positions, base_height, robot
    )
    if not result.success or np.max(np.abs(heights[remaining])) > 1e-4:
        raise RuntimeError(f"stance optimisation for {missing_leg} failed: {result.message}")
    return ThreeLegStance(
        missing_leg=missing_leg,
        joint_positions=joint_positions,
        base_height_m=base_height,
        margin_m=margin,
        center_of_mass_xy=com,
        feet_xy=triangle,
    )


def blocked_joint_stance(
    robot: RobotDescription, blocked: dict[int, float], search_half_range: float = 0.3
) -> np.ndarray:
    """The nominal pose with each blocked joint (index: angle) where it is and the free
    joints of its leg moved, within `search_half_range` of nominal, to put that leg's
    foot as near its nominal place (relative to the base) as they can: the box centre of
    a planner that walks with the fault."""
    nominal = robot.nominal_joint_positions()
    positions = nominal.copy()
    for index, angle in blocked.items():
        positions[index] = angle
    kinematics = _kinematics(robot, None)
    kinematics.set(nominal, 1.0)
    nominal_feet = kinematics.feet()
    per_leg = robot.joints_per_leg
    for leg in sorted({index // per_leg for index in blocked}):
        joints = [leg * per_leg + k for k in range(per_leg) if leg * per_leg + k not in blocked]
        if not joints:
            continue

        def foot_error(free: np.ndarray, leg: int = leg, joints: list[int] = joints) -> float:
            trial = positions.copy()
            trial[joints] = free
            kinematics.set(trial, 1.0)
            return float(np.sum((kinematics.feet()[leg] - nominal_feet[leg]) ** 2))

        low = np.maximum(
            nominal[joints] - search_half_range, robot.joint_position_lower_limits()[joints]
        )
        high = np.minimum(
            nominal[joints] + search_half_range, robot.joint_position_upper_limits()[joints]
        )
        result = minimize(
            foot_error,
            nominal[joints],
            method="L-BFGS-B",
            bounds=list(zip(low, high, strict=True)),
        )
        positions[joints] = np.clip(result.x, low, high)
    return positions


def _feet_down(
    joint_positions: np.ndarray, missing_leg: str, base_height: float, robot: RobotDescription
) -> np.ndarray:
    """The nominal pose with each remaining leg's hip pitch and knee set so that its foot
    touches the ground under the hip at `base_height` (a feasible start)."""
    positions = joint_positions.copy()
    kinematics = _kinematics(robot, None)
    leg_height = base_height - float(kinematics.foot_radii[0])
    upper, lower = kinematics.leg_lengths()
    # Foot straight under the hip: planar two-link inverse kinematics, knee bent back.
    cos_knee = (leg_height**2 - upper**2 - lower**2) / (2 * upper * lower)
    knee = -float(np.arccos(np.clip(cos_knee, -1.0, 1.0)))
    hip = -float(np.arctan2(lower * np.sin(knee), upper + lower * np.cos(knee)))
    per_leg = robot.joints_per_leg
    for i, leg in enumerate(robot.leg_names):
        if leg != missing_leg:
            positions[per_leg * i + 1 : per_leg * i + 3] = (hip, knee)
    return positions


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(module=__name__, description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--robot",
        default=robot_names()[0],
        help=f"{', '.join(robot_names())} (default: %(default)s)",
    )
    parser.add_argument("--leg", help="the missing lower leg (the robot's legs)")
    parser.add_argument(
        "--nominal",
        action="store_true",
        help="print the four-legged nominal pose (feet under the hips, the description's "
        "knee angle) and its standing height instead",
    )
    args = parser.parse_args(argv)
    if args.robot not in robot_names():
        return _refuse(f"unknown robot {args.robot!r}; valid robots: {', '.join(robot_names())}")
    robot = robot_description(args.robot)
    if args.nominal:
        return _print_nominal(robot)
    if args.leg not in robot.leg_names:
        return _refuse(
            f"unknown leg {args.leg!r}; valid legs: {', '.join(robot.leg_names)} (or --nominal)"
        )
    nominal_margin, *_ = evaluate_stance(
        args.leg,
        _feet_down(robot.nominal_joint_positions(), args.leg, robot.walking_base_height_m, robot),
        robot.walking_base_height_m,
        robot,
    )
    stance = optimize_three_leg_stance(args.leg, robot=robot)
    print(
        f"missing {args.leg}: margin {nominal_margin * 1e3:+.1f} mm at the nominal pose, "
        f"{stance.margin_m * 1e3:+.1f} mm at the optimised stance"
    )
    print("joint positions:", " ".join(f"{v:.4f}" for v in stance.joint_positions))
    return 0


def _print_nominal(robot: RobotDescription) -> int:
    knee = robot.nominal_leg_pose_rad[2]
    derived = nominal_leg_pose(robot, knee)
    print(
        f"{robot.name}: foot under the hip-pitch axis with the knee at {knee:g} rad: "
        f"hip pitch {derived[1]:.4f} rad (the description's: {robot.nominal_leg_pose_rad[1]:g})"
    )
    print(f"standing height of the nominal pose: {nominal_standing_height(robot):.4f} m")
    return 0


def _refuse(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
