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


def test_a_learned_controller_takes_planner_options_from_its_name():
    from drake_metaloco.blocks.controllers import make_controller

    expert = make_controller("expert:default?planner=icem&population=200&iterations=1&horizon=15")
    assert expert.config.planner == "icem"
    assert expert.config.planner_options == {"population": 200, "iterations": 1, "horizon": 15}
    assert expert.model_evaluations_per_step == 15 * (200 + 6 + 1)  # + kept elites + mean
    meta = make_controller("meta:four_conditions?horizon=20&inner_steps=0&temperature=0.5")
    assert meta.mpc.config.planner_options["horizon"] == 20  # the shipped planner's, H changed
    assert (meta.adapter.config.inner_steps, meta.adapter.config.temperature) == (0, 0.5)


def test_an_experts_stance_options_spread_the_box_it_plans_in():
    from drake_metaloco.blocks.controllers import make_controller
    from drake_metaloco.robots import robot_description

    robot = robot_description("spotmicro")
    plain = make_controller("expert:default_pushed")
    spread = make_controller("expert:default_pushed?hip_roll_out=0.15&hip_pitch_out=0.1")
    expected = robot.spread_stance(0.15, 0.1)
    assert np.allclose(spread.config.nominal_joint_positions, expected)
    assert spread.config.planner_options == plain.config.planner_options
    lower, upper = spread.action_limits()
    plain_lower, _ = plain.action_limits()
    # Left hip rolls out (+), right ones out (-); front hip pitches forward (-), rear back (+).
    assert np.allclose(lower - plain_lower, expected - robot.nominal_joint_positions())
    assert np.allclose((lower + upper) / 2, expected)
    only_roll = make_controller("expert:default_pushed?hip_roll_out=-0.05")
    assert np.allclose(only_roll.config.nominal_joint_positions, robot.spread_stance(-0.05, 0.0))


@pytest.mark.parametrize(
    ("spec", "named"),
    [
        ("expert:default?hip_roll_out=0.31", "hip_roll_out must be within ±0.3 rad"),
        ("expert:default?hip_pitch_out=wide", "stance option hip_pitch_out needs a finite number"),
    ],
)
def test_a_bad_stance_option_is_refused_by_name(spec, named):
    from drake_metaloco.blocks.controllers import ControllerError, make_controller

    with pytest.raises(ControllerError, match=named):
        make_controller(spec)


@pytest.mark.parametrize(
    ("spec", "named"),
    [
        ("expert:default?popsize=3", "popsize=3"),
        ("expert:default?planner=mpc", "random_shooting"),
        ("expert:default?num_sequences=100", "num_sequences"),  # not an option of CEM
        ("expert:default?population=many", "population"),
        ("meta:four_conditions?no_such=1", "inner_steps"),
    ],
)
def test_a_bad_planner_option_names_the_valid_ones(spec, named):
    from drake_metaloco.blocks.controllers import ControllerError, make_controller

    with pytest.raises(ControllerError, match=named):
        make_controller(spec)
