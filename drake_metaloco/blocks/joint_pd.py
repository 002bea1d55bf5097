"""The servos' joint PD loop at 250 Hz, a zero-order hold on the torque."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

PD_PERIOD_S = 1.0 / 250.0


class JointPdController(LeafSystem):
    """Joint PD whose torque is computed every `period` and held in between.

    τ = clip(Kp·(q_d − q) − Kd·q̇, ±τ_max), to zero desired velocity as the servos do.

    .. pydrake_system::

        name: JointPdController
        input_ports:
        - estimated_state
        - desired_joint_positions
        output_ports:
        - control

    Args:
        kp: position gains per joint (N·m/rad).
        kd: velocity gains per joint (N·m·s/rad).
        torque_limit: actuator effort limit (N·m), a scalar or one per joint.
        period: update period (s), 1/250 by default.
    """

    def __init__(
        self,
        kp: np.ndarray,
        kd: np.ndarray,
        torque_limit: float | np.ndarray,
        period: float = PD_PERIOD_S,
    ) -> None:
        super().__init__()
        self._kp = np.asarray(kp, dtype=float)
        self._kd = np.asarray(kd, dtype=float)
        if self._kp.shape != self._kd.shape or self._kp.ndim != 1:
            raise ValueError("kp and kd must be vectors of the same length")
        num_joints = self._kp.size
        self._torque_limit = np.broadcast_to(np.asarray(torque_limit, float), (num_joints,)).copy()
        self._estimated_state_port = self.DeclareVectorInputPort("estimated_state", 2 * num_joints)
        self._desired_positions_port = self.DeclareVectorInputPort(
            "desired_joint_positions", num_joints
        )
        self._torque_index = self.DeclareDiscreteState(num_joints)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._UpdateTorque)
        self.DeclareStateOutputPort("control", self._torque_index)

    def _UpdateTorque(self, context: Context, discrete_state: DiscreteValues) -> None:
        state = self._estimated_state_port.Eval(context)
        num_joints = self._kp.size
        q, v = state[:num_joints], state[num_joints:]
        q_desired = self._desired_positions_port.Eval(context)
        torque = self._kp * (q_desired - q) - self._kd * v
        np.clip(torque, -self._torque_limit, self._torque_limit, out=torque)
        discrete_state.set_value(self._torque_index, torque)
