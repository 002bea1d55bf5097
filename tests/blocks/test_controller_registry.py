"""What the controller package tells its callers: the shipped models, a model folder's robot,
the torch threading rule, and the meta-adapter's likelihood port before its first step."""

import numpy as np
import pytest
import torch

from drake_metaloco.blocks.controllers import (
    DEFAULT_TORCH_THREADS,
    ControllerError,
    make_controller,
    set_torch_threads,
)
from drake_metaloco.blocks.controllers.meta_adapter import TransitionWindow, shipped_meta_models
from drake_metaloco.blocks.controllers.mpc import shipped_experts
from drake_metaloco.blocks.controllers.registry import model_robot
from drake_metaloco.robots import robot_description


@pytest.fixture
def restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_the_threading_rule_sets_torch_and_refuses_zero(restore_threads):
    assert set_torch_threads(1) == 1 and torch.get_num_threads() == 1
    assert set_torch_threads() == DEFAULT_TORCH_THREADS == torch.get_num_threads()
    with pytest.raises(ControllerError, match=r"^--threads must be at least 1, got 0$"):
        set_torch_threads(0)


def test_the_shipped_models_are_listed_by_name_in_order():
    experts, metas = shipped_experts(), shipped_meta_models()
    assert {"default", "default_pushed", "a1", "leg_loss_front_right_long"} <= set(experts)
    assert {"three_legs", "four_conditions", "a1_three_conditions"} <= set(metas)
    assert experts == sorted(experts) and metas == sorted(metas)
    assert not set(experts) & set(metas)  # each list only holds its kind's folders


def test_a_model_folder_names_its_robot_or_is_the_spotmicros(tmp_path):
    assert model_robot({}, tmp_path) == "spotmicro"
    assert model_robot({"robot": "a1"}, tmp_path, robot_description("a1")) == "a1"
    with pytest.raises(ValueError) as refused:
        model_robot({"robot": "a1"}, tmp_path / "expert.json", robot_description("spotmicro"))
    assert str(refused.value).startswith(
        f"{tmp_path / 'expert.json'} is a model of the a1 robot; this scenario's robot is the "
        "spotmicro (its default controller: expert:default)"
    )


def test_the_adapters_window_starts_empty_and_its_likelihoods_are_its_belief():
    window = TransitionWindow.empty(34, 12)
    assert window.states.shape == (0, 34) and window.next_states.shape == (0, 34)
    assert window.actions.shape == (0, 12)
    adapter = make_controller("meta:four_conditions").adapter
    context = adapter.CreateDefaultContext()
    likelihoods = adapter.GetOutputPort("condition_likelihoods").Eval(context)
    assert likelihoods.shape == (len(adapter.condition_names),)
    assert likelihoods.sum() == pytest.approx(1.0)
    assert np.all(likelihoods >= 0.0)
