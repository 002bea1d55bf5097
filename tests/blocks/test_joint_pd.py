"""The joint PD block: 250 Hz, torque held between ticks, clipped."""

import numpy as np
import pytest

from drake_metaloco.blocks.joint_pd import JointPdController


def tick(system, context):
    """Runs the system's periodic discrete update once, as a Simulator would."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().value())


def test_joint_pd_holds_its_torque_between_ticks_and_clips():
    kp, kd = np.full(2, 10.0), np.full(2, 0.5)
    pd = JointPdController(kp, kd, torque_limit=3.0)
    context = pd.CreateDefaultContext()
    pd.GetInputPort("estimated_state").FixValue(context, [0.0, 0.0, 0.0, 2.0])
    pd.GetInputPort("desired_joint_positions").FixValue(context, [0.1, 1.0])
    assert np.all(pd.GetOutputPort("control").Eval(context) == 0.0)  # nothing until a tick
    tick(pd, context)
    torque = pd.GetOutputPort("control").Eval(context)
    assert torque[0] == pytest.approx(10.0 * 0.1)
    assert torque[1] == pytest.approx(3.0)  # 10·1 − 0.5·2 = 9 clipped to 3
    pd.GetInputPort("desired_joint_positions").FixValue(context, [0.0, 0.0])
    assert torque[0] == pytest.approx(pd.GetOutputPort("control").Eval(context)[0])  # held


def test_joint_pd_runs_at_250_hz():
    pd = JointPdController(np.ones(12), np.ones(12), 3.0)
    attribute = pd.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attribute.period_sec() == pytest.approx(1 / 250)
    assert attribute.offset_sec() == 0.0
