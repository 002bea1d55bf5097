"""What every 50 Hz controller shares: its ports, its rate and its action history."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State

from drake_metaloco.blocks.observation import observation_names
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.learning.planning.sampling import HISTORY_LENGTH
from drake_metaloco.robots import RobotDescription, robot_description


class JointTargetController(LeafSystem):
    """Base of the 50 Hz controllers that send desired joint positions to the PD.

    The discrete state holds the last three actions, oldest first; the output is the
    newest. Subclasses implement `NextAction`, which may also write state of their own
    (e.g. a planner's warm start) into the mutable `state`. The update is a periodic
    *unrestricted* update at t = 0, 0.02, …: it runs before the PD's discrete update at
    the same tick, so the PD servos to the new target at once.

    .. pydrake_system::

        name: JointTargetController
        input_ports:
        - observation
        - commanded_forward_velocity
        output_ports:
        - desired_joint_positions

    Args:
        period: the control period (s).
        robot: the robot it controls (default: SpotMicro); its joints are the actions.
    """

    def __init__(
        self, period: float = CONTROL_PERIOD_S, *, robot: RobotDescription | None = None
    ) -> None:
        super().__init__()
        self._robot = robot if robot is not None else robot_description()
        self._observation_port = self.DeclareVectorInputPort(
            "observation", len(observation_names(self._robot))
        )
        self._command_port = self.DeclareVectorInputPort("commanded_forward_velocity", 1)
        nominal = self._robot.nominal_joint_positions()
        self._history_index = self.DeclareDiscreteState(np.tile(nominal, HISTORY_LENGTH))
        self._seed_index = self.DeclareNumericParameter(BasicVector([0.0]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._UpdateAction)
        self.DeclareVectorOutputPort(
            "desired_joint_positions",
            self._robot.num_joints,
            self.CalcDesiredJointPositions,
            prerequisites_of_calc={self.xd_ticket()},
        )

    @property
    def robot(self) -> RobotDescription:
        """The robot whose joints it commands."""
        return self._robot

    def SetSeed(self, context: Context, seed: int) -> None:
        context.get_mutable_numeric_parameter(self._seed_index).SetAtIndex(0, float(seed))

    def seed(self, context: Context) -> int:
        return int(context.get_numeric_parameter(self._seed_index).GetAtIndex(0))

    def action_history(self, context: Context) -> np.ndarray:
        """The last HISTORY_LENGTH actions, shape (HISTORY_LENGTH, joints), oldest first."""
        history = context.get_discrete_state(self._history_index).get_value()
        return np.asarray(history).reshape(HISTORY_LENGTH, self._robot.num_joints)

    def step_index(self, context: Context) -> int:
        return int(round(context.get_time() / CONTROL_PERIOD_S))

    def NextAction(self, context: Context, history: np.ndarray, state: State) -> np.ndarray:
        raise NotImplementedError

    def _UpdateAction(self, context: Context, state: State) -> None:
        history = self.action_history(context)
        action = np.asarray(self.NextAction(context, history, state), dtype=float)
        updated = np.concatenate([history[1:].ravel(), action])
        state.get_mutable_discrete_state(self._history_index).set_value(updated)

    def CalcDesiredJointPositions(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.action_history(context)[-1])
