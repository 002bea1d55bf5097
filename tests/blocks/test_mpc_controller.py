"""The MPC block on its own: the condition the adapter chose picks the box it plans in, its
diagnostics, the modes it refuses, and an expert folder's robot."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.blocks.controllers.mpc import MpcController, load_expert, resolve_expert
from drake_metaloco.blocks.observation import observation_names
from drake_metaloco.learning import ForwardModel, ForwardModelConfig
from drake_metaloco.learning.planning.mpc_config import MpcConfig
from drake_metaloco.robots import robot_description


def _plan_once(mpc, adapted=None, amputated=None, joint_positions=None):
    """The MPC's first action from a still observation: every entry 0 but the joint
    positions (default 0 too), which its action history starts from."""
    context = mpc.CreateDefaultContext()
    observation = np.zeros(len(observation_names(mpc.robot)))
    if joint_positions is not None:
        observation[: mpc.robot.num_joints] = joint_positions
    mpc.GetInputPort("observation").FixValue(context, observation)
    mpc.GetInputPort("commanded_forward_velocity").FixValue(context, [0.5])
    if adapted is not None:
        mpc.GetInputPort("adapted_model").FixValue(context, AbstractValue.Make(adapted))
    if amputated is not None:
        mpc.GetInputPort("amputated").FixValue(context, [amputated])
    Simulator(mpc, context).AdvanceTo(1e-9)
    return mpc.GetOutputPort("desired_joint_positions").Eval(context).copy(), context


def _inside(action, limits) -> bool:
    lower, upper = limits
    return bool(np.all(action >= lower - 1e-6) and np.all(action <= upper + 1e-6))


def test_the_condition_the_adapter_chose_picks_the_box_the_mpc_plans_in():
    meta = make_controller("meta:three_legs?population=20&horizon=4")
    initial = meta.adapter.GetOutputPort("adapted_model").Eval(meta.adapter.CreateDefaultContext())
    limits = meta.mpc.condition_action_limits()
    actions = []
    for index in (0, 1):
        chosen = dataclasses.replace(initial, condition_index=index)
        actions.append(_plan_once(meta.mpc, adapted=chosen)[0])
        assert _inside(actions[-1], limits[index])
    # One step from the same pose with the same draws: only the box differs.
    assert not np.allclose(actions[0], actions[1])


def test_a_told_expert_plans_in_the_stance_after_the_loss_once_told():
    expert = make_controller("expert:leg_loss_front_right?population=20&horizon=4")
    before, after = expert.condition_action_limits()
    walking, told = _plan_once(expert, amputated=0.0)[0], _plan_once(expert, amputated=1.0)[0]
    assert _inside(walking, before) and _inside(told, after)
    assert not np.allclose(walking, told)


def test_told_of_the_loss_it_moves_faster_by_its_acceleration_scale_and_only_then():
    """At rest, one step's move is bounded by the acceleration limit: a·dt² (0.032 rad at
    the authors' 80 rad/s²). `acceleration_scale_after_loss` scales it once told, not
    before. The history rests where the boxes before and after the loss overlap."""
    one_step = 80.0 * 0.02**2
    moves = {}
    for scale in (1, 2):
        expert = make_controller(
            "expert:leg_loss_front_right?population=20&horizon=4"
            f"&acceleration_scale_after_loss={scale}"
        )
        (low, high), (told_low, told_high) = expert.condition_action_limits()
        low, high = np.maximum(low, told_low), np.minimum(high, told_high)
        assert np.all(low < high)
        rest = (low + high) / 2
        for amputated in (0.0, 1.0):
            context = expert.CreateDefaultContext()
            context.get_mutable_discrete_state(0).set_value(np.tile(rest, 3))
            expert.GetInputPort("observation").FixValue(context, np.zeros(34))
            expert.GetInputPort("commanded_forward_velocity").FixValue(context, [0.5])
            expert.GetInputPort("amputated").FixValue(context, [amputated])
            Simulator(expert, context).AdvanceTo(1e-9)
            action = expert.GetOutputPort("desired_joint_positions").Eval(context)
            moves[scale, amputated] = np.abs(action - rest).max()
    assert moves[1, 0.0] <= one_step + 1e-6 and moves[2, 0.0] <= one_step + 1e-6
    assert moves[1, 1.0] <= one_step + 1e-6 < moves[2, 1.0] <= 2 * one_step + 1e-6


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("expert:leg_loss_front_right?acceleration_scale_after_loss=0.5", r"in \[1, 10\]"),
        ("expert:leg_loss_front_right?acceleration_scale_after_loss=fast", "needs a finite number"),
        ("expert:default?acceleration_scale_after_loss=2", "for an expert told of a loss"),
    ],
)
def test_a_bad_acceleration_scale_is_refused_by_name(spec, message):
    from drake_metaloco.blocks.controllers import ControllerError

    with pytest.raises(ControllerError, match=message):
        make_controller(spec)


def test_the_mpcs_diagnostics_give_its_step_time_and_budget():
    expert = make_controller("expert:default?population=20&iterations=1&horizon=4")
    _, context = _plan_once(expert)
    diagnostics = expert.Diagnostics(context)
    assert set(diagnostics) == {"mpc_step_ms_median", "mpc_model_evaluations_per_step"}
    assert 0.01 < diagnostics["mpc_step_ms_median"] < 10_000.0  # milliseconds
    assert diagnostics["mpc_model_evaluations_per_step"] == expert.model_evaluations_per_step
    fresh = expert.Diagnostics(expert.CreateDefaultContext())
    assert fresh["mpc_step_ms_median"] is None


def _model(latent_dim=0, state_dim=34):
    config = ForwardModelConfig(state_dim=state_dim, action_dim=12, latent_dim=latent_dim)
    return ForwardModel(config)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: MpcController(_model(latent_dim=4), MpcConfig()),
         "a model with a condition latent needs adaptive=True"),
        (lambda: MpcController(_model(), MpcConfig(), condition_centers=[None]),
         "condition_centers needs adaptive=True"),
        (lambda: MpcController(_model(), MpcConfig(stance_after_loss=(0.0,) * 12), adaptive=True),
         "stance_after_loss is for an expert; a meta-controller's condition centres come from "
         "its conditions"),
        (lambda: MpcController(_model(state_dim=30), MpcConfig()),
         "the model maps 30 states and 12 actions; the spotmicro needs 34 and 12"),
    ],
)  # fmt: skip
def test_modes_the_arguments_do_not_describe_are_refused(build, message):
    with pytest.raises(ValueError) as refused:
        build()
    assert str(refused.value) == message


def test_an_expert_folder_loads_for_its_robot_on_the_cpu():
    folder = resolve_expert("a1")
    model, config = load_expert(folder)  # any robot; the folder's
    assert str(next(model.parameters()).device) == "cpu"
    assert config.planner_options
    with pytest.raises(ValueError, match=f"^{folder / 'expert.json'} is a model of the a1"):
        load_expert(folder, robot=robot_description("spotmicro"))
