"""A lower leg lost, flagged from the joint state: its knee stops dead while commanded on."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_metaloco.blocks.observation import observation_names
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.robots import RobotDescription, robot_description


@dataclasses.dataclass(frozen=True)
class LegLossDetectorConfig:
    """When a knee counts as stopped dead.

    A working knee on a walking robot never stops between two control steps while its
    target moves: over 24 000 knee-steps of healthy walks (default, slippery, a blocked
    hip-pitch motor, three-legged gaits) it moved at least 8.5e-6 rad per step and turned
    at at least 4.6e-4 rad/s. The knee of a lost lower leg is locked (the Amputation
    block): it moves 0 rad at 0 rad/s. The thresholds sit two orders of magnitude below
    the healthy minima. A robot standing still (its targets not moving) is never judged.
    """

    #: At most this far (rad) from one control step to the next, ...
    still_position_rad: float = 1e-7
    #: ... turning at most this fast (rad/s) now, ...
    still_velocity_rad_s: float = 1e-5
    #: ... while its target moved at least this far (rad) at the step before.
    moved_target_rad: float = 5e-3


class LegLossDetector(LeafSystem):
    """Flags the leg whose lower part is gone, one control step after the loss.

    Every control step it compares each knee with the step before: a knee that did not
    move and does not turn although its target moved at the last step belongs to a leg
    that has lost its lower part. The flag is latched: a leg once lost stays lost. The
    output is computed from the observation now and the state of the step before, so a
    controller reading it at the step after the loss acts on it at once.

    .. pydrake_system::

        name: LegLossDetector
        input_ports:
        - observation
        - desired_joint_positions
        output_ports:
        - lost_legs

    `lost_legs` holds one entry per leg (the robot's `leg_names` order): 1 for a leg
    found lost, else 0. `detected_at_step(context)` says at which control step each was
    found.

    Args:
        config: the thresholds.
        period: the control period (s).
        robot: the robot's description (default: SpotMicro); its knee is each leg's last
            joint.
    """

    def __init__(
        self,
        config: LegLossDetectorConfig | None = None,
        *,
        period: float = CONTROL_PERIOD_S,
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__()
        self._config = config if config is not None else LegLossDetectorConfig()
        self._robot = robot if robot is not None else robot_description()
        legs, per_leg = len(self._robot.leg_names), self._robot.joints_per_leg
        self._knees = np.arange(legs) * per_leg + per_leg - 1
        self._knee_velocities = self._robot.num_joints + self._knees
        nominal_knees = self._robot.nominal_joint_positions()[self._knees]
        # Discrete state: [have a step before, knee q then, knee target then, found at step].
        self._layout = np.cumsum([1, legs, legs, legs])
        initial = np.concatenate([[0.0], nominal_knees, nominal_knees, -np.ones(legs)])
        self._state_index = self.DeclareDiscreteState(initial)
        self._observation_port = self.DeclareVectorInputPort(
            "observation", len(observation_names(self._robot))
        )
        self._targets_port = self.DeclareVectorInputPort(
            "desired_joint_positions", self._robot.num_joints
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)
        self.DeclareVectorOutputPort("lost_legs", legs, self.CalcLostLegs)
        self._period = period

    @property
    def config(self) -> LegLossDetectorConfig:
        return self._config

    @property
    def robot(self) -> RobotDescription:
        return self._robot

    def _split(self, state: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
        have, q_then, target_then, found = np.split(state, self._layout[:-1])
        return bool(have[0] > 0.5), q_then, target_then, found

    def _stopped_now(self, context: Context) -> np.ndarray:
        """Which knees stopped dead since the step before (False at the first step)."""
        have, q_then, target_then, _ = self._split(
            context.get_discrete_state(self._state_index).get_value()
        )
        if not have:
            return np.zeros(len(self._knees), dtype=bool)
        observation = self._observation_port.Eval(context)
        target = self._targets_port.Eval(context)[self._knees]
        config = self._config
        return (
            (np.abs(observation[self._knees] - q_then) <= config.still_position_rad)
            & (np.abs(observation[self._knee_velocities]) <= config.still_velocity_rad_s)
            & (np.abs(target - target_then) >= config.moved_target_rad)
        )

    def _found(self, context: Context) -> np.ndarray:
        """The step at which each leg was found lost (−1: not lost), counting now."""
        _, _, _, found = self._split(context.get_discrete_state(self._state_index).get_value())
        step = round(context.get_time() / self._period)
        return np.where((found < 0) & self._stopped_now(context), step, found)

    def _Update(self, context: Context, discrete_state: DiscreteValues) -> None:
        observation = self._observation_port.Eval(context)
        target = self._targets_port.Eval(context)[self._knees]
        found = self._found(context)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            np.concatenate([[1.0], observation[self._knees], target, found])
        )

    def CalcLostLegs(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector((self._found(context) >= 0).astype(float))

    def detected_at_step(self, context: Context) -> dict[str, int | None]:
        """Each leg's control step of detection (None: not found lost), as of the state."""
        _, _, _, found = self._split(context.get_discrete_state(self._state_index).get_value())
        return {
            leg: (int(step) if step >= 0 else None)
            for leg, step in zip(self._robot.leg_names, found, strict=True)
        }
