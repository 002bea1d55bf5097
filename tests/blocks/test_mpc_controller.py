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


def _plan_once(mpc, adapted=None, amputated=None):
    """The MPC's first action, standing still at the nominal pose."""
    context = mpc.CreateDefaultContext()
    mpc.GetInputPort("observation").FixValue(context, np.zeros(len(observation_names(mpc.robot))))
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
