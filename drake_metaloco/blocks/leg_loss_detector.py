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

    A working knee on a walking robot never stops while its target moves: over 24 000
    knee-steps of healthy walks (default, slippery, a blocked hip-pitch motor, three-legged
    gaits) it turned at at least 4.6e-4 rad/s and moved at least 8.5e-6 rad per step. The
    knee of a lost lower leg is locked (the Amputation block): 0 rad/s from the loss on.
    The thresholds sit well below the healthy minima. A robot standing still (its targets
    not moving) is never judged.
    """

    #: Turning at most this fast (rad/s) ...
    still_velocity_rad_s: float = 1e-5
    #: ... while its target moved at least this far (rad) at one of the last two steps.
    moved_target_rad: float = 5e-3
    #: True: only once it has also not moved since the step before (at most
    #: `still_position_rad`): one step later. On seeds 50-59 of `late_leg_loss_time_s` the
    #: front-right told expert survived 9 of 10 losses found at once and 6 of 10 found a
    #: step later, so the default judges on the velocity alone.
    confirm_with_position: bool = False
    still_position_rad: float = 1e-7

    def __post_init__(self) -> None:
        for name in ("still_velocity_rad_s", "moved_target_rad", "still_position_rad"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"the detector's {name} must be > 0, got {getattr(self, name)}")


class LegLossDetector(LeafSystem):
    """Flags the leg whose lower part is gone, at the control step of the loss.

    A knee that does not turn although its target moved at one of the last two steps
    (and, with `confirm_with_position`, has not moved since the step before) belongs to a
    leg that has lost its lower part. The flag is latched: a leg once lost stays lost. The
    output is computed from the observation now and the state of the steps before, so a
    controller reading it at the step of the loss acts on it at once, whether its update
    comes before this block's or after.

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
        legs = len(self._robot.leg_names)
        self._knees = self._robot.knee_indices
        self._knee_velocities = self._robot.num_joints + self._knees
        nominal_knees = self._robot.nominal_joint_positions()[self._knees]
        # Discrete state: [have a step before, knee q then, the knee targets seen at the
        # last two steps, found at step].
        self._layout = np.cumsum([1, legs, legs, legs, legs])
        initial = np.concatenate(
            [[0.0], nominal_knees, nominal_knees, nominal_knees, -np.ones(legs)]
        )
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
        """(have a step before, knee q then, the knee targets seen (2, legs), found)."""
        have, q_then, older, newer, found = np.split(state, self._layout[:-1])
        return bool(have[0] > 0.5), q_then, np.array([older, newer]), found

    def _stopped_now(self, context: Context) -> np.ndarray:
        """Which knees stopped dead since the step before (False at the first step)."""
        have, q_then, seen, _ = self._split(
            context.get_discrete_state(self._state_index).get_value()
        )
        if not have:
            return np.zeros(len(self._knees), dtype=bool)
        observation = self._observation_port.Eval(context)
        # The targets seen at the last two steps and now: whether the controller's update
        # at a step comes before this block's or after, its last change is among them.
        targets = np.vstack([seen, self._targets_port.Eval(context)[self._knees]])
        moved = np.abs(np.diff(targets, axis=0)).max(axis=0)
        config = self._config
        still = np.abs(observation[self._knees] - q_then) <= config.still_position_rad
        return (
            (still | (not config.confirm_with_position))
            & (np.abs(observation[self._knee_velocities]) <= config.still_velocity_rad_s)
            & (moved >= config.moved_target_rad)
        )

    def _found(self, context: Context) -> np.ndarray:
        """The step at which each leg was found lost (−1: not lost), counting now."""
        _, _, _, found = self._split(context.get_discrete_state(self._state_index).get_value())
        step = round(context.get_time() / self._period)
        return np.where((found < 0) & self._stopped_now(context), step, found)

    def _Update(self, context: Context, discrete_state: DiscreteValues) -> None:
        observation = self._observation_port.Eval(context)
        _, _, seen, _ = self._split(context.get_discrete_state(self._state_index).get_value())
        target = self._targets_port.Eval(context)[self._knees]
        found = self._found(context)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            np.concatenate([[1.0], observation[self._knees], seen[1], target, found])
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
