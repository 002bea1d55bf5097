"""A blocked motor, flagged from the joint state: a joint locked still while commanded on."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_metaloco.blocks.observation import observation_names
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.robots import RobotDescription


@dataclasses.dataclass(frozen=True)
class MotorFaultDetectorConfig:
    """When a joint counts as blocked.

    A blocked motor is a locked joint (the MotorFault block): it reads exactly 0 rad/s.
    A working joint passes through zero velocity at each reversal but a sample never
    catches it there within float noise, so the threshold is the locked joint's own
    signature (as `LegLossDetectorConfig`'s for the knees).
    """

    #: Turning at most this fast (rad/s) ...
    still_velocity_rad_s: float = 1e-9
    #: ... while its target moved at least this far (rad) at one of the last two steps
    #: (a joint standing still is not judged). The exact zero is the evidence, so this is
    #: small: with the leg-loss detector's 5e-3 a hip blocked while its target was turning
    #: round (moves of 4.6e-3 and 0 rad) was found one step late. Once flagged, a joint
    #: stays flagged while it stays still (its planner then holds its target), and is free
    #: again as soon as it turns.
    moved_target_rad: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("still_velocity_rad_s", "moved_target_rad"):
            if not getattr(self, name) > 0.0:
                raise ValueError(
                    f"the fault detector's {name} must be > 0, got {getattr(self, name)}"
                )


class MotorFaultDetector(LeafSystem):
    """Flags each joint whose motor is blocked, at the control step it is found.

    .. pydrake_system::

        name: MotorFaultDetector
        input_ports:
        - observation
        - desired_joint_positions
        output_ports:
        - blocked_joints

    `blocked_joints` holds one entry per joint (the robot's joint order): 1 while the
    joint is found blocked, else 0; the joint's angle is in the observation. A knee locked
    by a lost lower leg is flagged too: `LegLossDetector` tells the two apart.
    `first_detected_at_step(context)` says when each joint was first found blocked.

    Args:
        robot: the robot's description.
        config: the thresholds.
        period: the control period (s).
    """

    def __init__(
        self,
        robot: RobotDescription,
        config: MotorFaultDetectorConfig | None = None,
        *,
        period: float = CONTROL_PERIOD_S,
    ) -> None:
        super().__init__()
        self._config = config if config is not None else MotorFaultDetectorConfig()
        self._robot = robot
        joints = robot.num_joints
        nominal = robot.nominal_joint_positions()
        # Discrete state: [have a step before, targets seen at the last two steps, flagged
        # now, first found at step].
        self._layout = np.cumsum([1, joints, joints, joints, joints])
        initial = np.concatenate([[0.0], nominal, nominal, np.zeros(joints), -np.ones(joints)])
        self._state_index = self.DeclareDiscreteState(initial)
        self._observation_port = self.DeclareVectorInputPort(
            "observation", len(observation_names(robot))
        )
        self._targets_port = self.DeclareVectorInputPort("desired_joint_positions", joints)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)
        self.DeclareVectorOutputPort("blocked_joints", joints, self.CalcBlockedJoints)
        self._period = period

    @property
    def config(self) -> MotorFaultDetectorConfig:
        return self._config

    def _split(self, state: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
        """(have a step before, targets seen (2, joints), flagged, first found at step)."""
        have, older, newer, flagged, found = np.split(state, self._layout[:-1])
        return bool(have[0] > 0.5), np.array([older, newer]), flagged > 0.5, found

    def _blocked_now(self, context: Context) -> np.ndarray:
        have, seen, flagged, _ = self._split(
            context.get_discrete_state(self._state_index).get_value()
        )
        if not have:
            return np.zeros(self._robot.num_joints, dtype=bool)
        velocities = np.asarray(self._observation_port.Eval(context))[
            self._robot.num_joints : 2 * self._robot.num_joints
        ]
        # Whether the controller's update at a step comes before this block's or after,
        # its last change is among the last two targets seen and the current one.
        targets = np.vstack([seen, self._targets_port.Eval(context)])
        moved = np.abs(np.diff(targets, axis=0)).max(axis=0) >= self._config.moved_target_rad
        still = np.abs(velocities) <= self._config.still_velocity_rad_s
        return still & (moved | flagged)

    def _Update(self, context: Context, discrete_state: DiscreteValues) -> None:
        _, seen, _, found = self._split(context.get_discrete_state(self._state_index).get_value())
        blocked = self._blocked_now(context)
        step = round(context.get_time() / self._period)
        found = np.where((found < 0) & blocked, step, found)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            np.concatenate(
                [[1.0], seen[1], self._targets_port.Eval(context), blocked.astype(float), found]
            )
        )

    def CalcBlockedJoints(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._blocked_now(context).astype(float))

    def first_detected_at_step(self, context: Context) -> dict[str, int]:
        """The control step at which each joint ever found blocked was first found."""
        _, _, _, found = self._split(context.get_discrete_state(self._state_index).get_value())
        return {
            joint: int(step)
            for joint, step in zip(self._robot.joint_names, found, strict=True)
            if step >= 0
        }
