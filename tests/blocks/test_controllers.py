"""The simple controllers and the controller names."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_metaloco import robot
from drake_metaloco.blocks.controllers import ControllerError, make_controller


def test_stand_controller_outputs_the_nominal_pose():
    controller = make_controller("stand")
    context = controller.CreateDefaultContext()
    assert controller.GetOutputPort("desired_joint_positions").Eval(context) == pytest.approx(
        robot.nominal_joint_positions()
    )


@pytest.mark.parametrize("name", ["random", "random_unconstrained"])
def test_random_controller_stays_in_the_action_box(name):
    controller = make_controller(name)
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    controller.GetInputPort("observation").FixValue(context, np.zeros(34))
    controller.GetInputPort("commanded_forward_velocity").FixValue(context, [0.5])
    controller.SetSeed(context, 7)
    actions = []
    for step in range(60):
        simulator.AdvanceTo(step * 0.02 + 0.01)  # just after the update at step·0.02
        actions.append(controller.GetOutputPort("desired_joint_positions").Eval(context).copy())
    actions = np.array(actions)
    assert np.all(actions >= robot.action_lower_limits() - 1e-6)
    assert np.all(actions <= robot.action_upper_limits() + 1e-6)
    velocity = np.abs(np.diff(actions, axis=0)) / 0.02
    if name == "random":
        assert velocity.max() <= robot.VELOCITY_LIMIT + 1e-3
    else:
        assert velocity.max() > robot.VELOCITY_LIMIT  # the ablation is not smooth


def test_unknown_controller_names_the_choices():
    with pytest.raises(ControllerError, match="valid controllers: stand, random"):
        make_controller("walk")
