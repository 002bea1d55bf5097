"""The state the learning uses, computed from the plant state.

Layout (34 values for a 12-joint robot, `observation_names(robot)`, documented here once):

====================  =======  ==============================================
names                 indices  meaning
====================  =======  ==============================================
`<joint>_q`           0–11     joint positions (rad), in the robot's joint order
`<joint>_v`           12–23    joint velocities (rad/s)
roll, pitch, yaw      24–26    base orientation, extrinsic X-Y-Z angles (rad)
roll_rate …           27–29    base angular velocity in the base frame (rad/s)
forward_velocity      30       base velocity along the heading (yaw) frame's x (m/s)
lateral_velocity      31       along the heading frame's y (m/s)
vertical_velocity     32       along world z (m/s)
height                33       base origin height above the ground (m)
====================  =======  ==============================================
"""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from drake_metaloco.learning.mirror import Mirror
from drake_metaloco.learning.planning.reward import StateIndices
from drake_metaloco.robots import RobotDescription, mirrored_name, robot_description

#: The entries after the joints', the same for every robot.
BASE_NAMES: tuple[str, ...] = (
    "roll",
    "pitch",
    "yaw",
    "roll_rate",
    "pitch_rate",
    "yaw_rate",
    "forward_velocity",
    "lateral_velocity",
    "vertical_velocity",
    "height",
)


def observation_names(robot: RobotDescription | None = None) -> tuple[str, ...]:
    """The observation's entry names for `robot` (default: SpotMicro)."""
    joints = (robot if robot is not None else robot_description()).joint_names
    return (
        tuple(f"{name}_q" for name in joints) + tuple(f"{name}_v" for name in joints) + BASE_NAMES
    )


def reward_indices(robot: RobotDescription | None = None) -> StateIndices:
    """Where the walking reward reads its quantities in `robot`'s observation."""
    return StateIndices.from_names(observation_names(robot))


OBSERVATION_NAMES: tuple[str, ...] = observation_names()  # the SpotMicro's
Observation = namedview("Observation", OBSERVATION_NAMES)
OBSERVATION_SIZE = len(OBSERVATION_NAMES)
ROLL, PITCH, YAW = (OBSERVATION_NAMES.index(name) for name in ("roll", "pitch", "yaw"))
#: Where the walking reward reads its quantities in this layout.
REWARD_INDICES = reward_indices()
FORWARD_VELOCITY = OBSERVATION_NAMES.index("forward_velocity")
HEIGHT = OBSERVATION_NAMES.index("height")


def base_index(name: str) -> int:
    """Where a base entry (`BASE_NAMES`) sits, counted from the end (a negative index):
    the same in every robot's observation."""
    return BASE_NAMES.index(name) - len(BASE_NAMES)


# Entries whose sign flips in the mirror image (y -> -y): angles and rates about x and z,
# and the lateral velocity; and the joints the robot's description says turn about x.
_MIRROR_NEGATED = ("roll", "yaw", "roll_rate", "yaw_rate", "lateral_velocity")


def observation_mirror(robot: RobotDescription | None = None) -> Mirror:
    """The observation of the mirror-image robot (left and right swapped)."""
    robot = robot if robot is not None else robot_description()
    negated_joints = {name for name in robot.joint_names if robot.mirror_negates(name)}

    def negates(name: str) -> bool:
        return name in _MIRROR_NEGATED or name[:-2] in negated_joints  # drop "_q" / "_v"

    return Mirror.from_names(observation_names(robot), mirrored_name, negates)


def action_mirror(robot: RobotDescription | None = None) -> Mirror:
    """The joint targets of the mirror-image robot."""
    robot = robot if robot is not None else robot_description()
    return Mirror.from_names(robot.joint_names, mirrored_name, robot.mirror_negates)


def observation_from_state(
    q_base: np.ndarray,
    v_base: np.ndarray,
    q_joints: np.ndarray,
    v_joints: np.ndarray,
) -> np.ndarray:
    """The observation from the floating base (quaternion wxyz + xyz; ω_W, v_W) and joints."""
    quaternion = q_base[:4] / np.linalg.norm(q_base[:4])
    rpy = RollPitchYaw(Quaternion(quaternion))
    R_WB = rpy.ToRotationMatrix().matrix()
    w_B = R_WB.T @ v_base[:3]
    cos_yaw, sin_yaw = np.cos(rpy.yaw_angle()), np.sin(rpy.yaw_angle())
    v_W = v_base[3:]
    forward = cos_yaw * v_W[0] + sin_yaw * v_W[1]
    lateral = -sin_yaw * v_W[0] + cos_yaw * v_W[1]
    return np.concatenate(
        [q_joints, v_joints, rpy.vector(), w_B, [forward, lateral, v_W[2], q_base[6]]]
    )


class ObservationSystem(LeafSystem):
    """Maps the plant state to the learning's observation.

    .. pydrake_system::

        name: ObservationSystem
        input_ports:
        - plant_state
        output_ports:
        - observation

    Args:
        plant: the finalized plant whose state is connected to `plant_state`.
        robot: the robot's description (default: SpotMicro).
    """

    def __init__(self, plant: MultibodyPlant, robot: RobotDescription | None = None) -> None:
        super().__init__()
        robot = robot if robot is not None else robot_description()
        base = plant.GetBodyByName(robot.base_body)
        if not base.is_floating_base_body():
            raise ValueError(f"the {robot.name} base must be a floating body")
        num_positions = plant.num_positions()
        self._base_q = slice(base.floating_positions_start(), base.floating_positions_start() + 7)
        v_start = num_positions + base.floating_velocities_start_in_v()
        self._base_v = slice(v_start, v_start + 6)
        joints = [plant.GetJointByName(name) for name in robot.model_joint_names]
        self._joint_q = np.array([joint.position_start() for joint in joints])
        self._joint_v = np.array([num_positions + joint.velocity_start() for joint in joints])
        self._plant_state_port = self.DeclareVectorInputPort(
            "plant_state", num_positions + plant.num_velocities()
        )
        self.DeclareVectorOutputPort(
            "observation", len(observation_names(robot)), self.CalcObservation
        )

    def CalcObservation(self, context: Context, output: BasicVector) -> None:
        x = self._plant_state_port.Eval(context)
        output.SetFromVector(
            observation_from_state(
                x[self._base_q], x[self._base_v], x[self._joint_q], x[self._joint_v]
            )
        )
