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

    The knee of a lost lower leg is locked (the Amputation block): it reads exactly
    0 rad/s from the loss on. A working knee passes through zero velocity at every
    reversal, so a sample can catch it nearly still: on flat ground, seed 7003, the
    front-left knee read 5.7e-6 rad/s at 3.1 s while its target moved, and the old
    threshold of 1e-5 rad/s reported the leg lost. The threshold is therefore the locked
    joint's own signature, zero within float noise, not a slow healthy knee. A robot
    standing still (its targets not moving) is never judged.
    """

    #: Turning at most this fast (rad/s): a locked joint's exact zero, within float noise ...
    still_velocity_rad_s: float = 1e-9
    #: ... while its target moved at least this far (rad) at one of the last two steps.
    moved_target_rad: float = 5e-3
    #: True: only once it has also not moved since the step before (at most
    #: `still_position_rad`): one step later. On seeds 50-59 of `late_leg_loss_time_s` the
    #: front-right told expert survived 9 of 10 losses found at once and 6 of 10 found a
    #: step later, so the default judges on the velocity alone.
    confirm_with_position: bool = False
    still_position_rad: float = 1e-7
    #: A knee locked farther than this from its nominal angle (rad) is a blocked motor,
    #: not a lost leg (None: every locked knee is a lost leg). Walking keeps each knee in
    #: its box (the SpotMicro's: nominal ± 0.2 rad) within the PD's overshoot: over 12
    #: healthy any_leg walks (default, slippery, pushes) the farthest was 0.30 rad, once,
    #: and 0.26 rad the next. A lower leg lost at that instant would be taken for a
    #: blocked knee; a blocked knee nearer its nominal angle than this for a lost leg.
    blocked_knee_offset_rad: float | None = None

    def __post_init__(self) -> None:
        for name in ("still_velocity_rad_s", "moved_target_rad", "still_position_rad"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"the detector's {name} must be > 0, got {getattr(self, name)}")
        if self.blocked_knee_offset_rad is not None and not self.blocked_knee_offset_rad > 0:
            raise ValueError(
                f"the detector's blocked_knee_offset_rad must be > 0, got "
                f"{self.blocked_knee_offset_rad}"
            )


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
        self._nominal_knees = nominal_knees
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
        stopped = (
            (still | (not config.confirm_with_position))
            & (np.abs(observation[self._knee_velocities]) <= config.still_velocity_rad_s)
            & (moved >= config.moved_target_rad)
        )
        if config.blocked_knee_offset_rad is not None:
            offset = np.abs(observation[self._knees] - self._nominal_knees)
            stopped &= offset <= config.blocked_knee_offset_rad
        return stopped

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
