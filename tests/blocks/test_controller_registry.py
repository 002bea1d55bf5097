"""What the controller package tells its callers: the shipped models, a model folder's robot,
the torch threading rule, and the meta-adapter's likelihood port before its first step."""

import os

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


def test_the_threading_rule_sets_torch_and_refuses_zero_or_more_than_the_cores(restore_threads):
    assert set_torch_threads(1) == 1 and torch.get_num_threads() == 1
    assert set_torch_threads() == DEFAULT_TORCH_THREADS == torch.get_num_threads()
    cores = os.cpu_count() or 1
    assert set_torch_threads(cores) == cores == torch.get_num_threads()
    for threads in (0, cores + 1):
        expected = rf"^--threads must be in \[1, {cores}\] \(this machine's cores\), got {threads}$"
        with pytest.raises(ControllerError, match=expected):
            set_torch_threads(threads)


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


def _stepped_adapter(steps: int, **options):
    """The four-conditions adapter alone, fed one fixed transition every 50 Hz step."""
    from pydrake.systems.analysis import Simulator

    adapter = make_controller("meta:four_conditions").adapter
    if options:
        from drake_metaloco.blocks.controllers.meta_adapter import MetaAdapterSystem

        adapter = MetaAdapterSystem(adapter.meta_model, adapter.config.__class__(**options))
    context = adapter.CreateDefaultContext()
    rng = np.random.default_rng(0)
    adapter.GetInputPort("observation").FixValue(context, rng.normal(0.0, 0.1, 34))
    adapter.GetInputPort("desired_joint_positions").FixValue(context, rng.normal(0.0, 0.1, 12))
    simulator = Simulator(adapter, context)
    simulator.AdvanceTo(0.02 * (steps - 1) + 1e-9)
    return adapter, context


def test_the_adapters_belief_accumulates_over_steps():
    # The same evidence step after step: once the window is full each step sees the same
    # transitions, and only the belief carried from the last step moves the likelihoods.
    adapter, context = _stepped_adapter(12, window=5, inner_steps=0, switch_probability=0.05)
    log = adapter.step_log(context)
    assert len(log) == 12
    certainty = [float(np.max(likelihoods)) for _, likelihoods, _ in log[6:]]
    assert np.all(np.diff(certainty) > 0)


def test_the_adapters_diagnostics_name_each_step():
    adapter, context = _stepped_adapter(4)
    diagnostics = adapter.Diagnostics(context)
    assert set(diagnostics) == {
        "adapter_step_ms_median",
        "condition_times_s",
        "condition_likelihoods",
        "condition_names",
        "most_likely_condition_share",
    }
    chosen = diagnostics["condition_likelihoods"].argmax(axis=1)
    shares = diagnostics["most_likely_condition_share"]
    assert list(shares) == list(adapter.condition_names)
    assert sum(shares.values()) == pytest.approx(1.0)
    assert shares[adapter.condition_names[chosen[-1]]] >= 0.25  # one step of four at least
    assert np.allclose(diagnostics["condition_times_s"], [0.0, 0.02, 0.04, 0.06])
    assert diagnostics["condition_likelihoods"].shape == (4, len(adapter.condition_names))
    assert diagnostics["condition_names"] == list(adapter.condition_names)
    assert 0.01 < diagnostics["adapter_step_ms_median"] < 10_000.0  # milliseconds
    assert adapter.Diagnostics(adapter.CreateDefaultContext()) == {}


def test_the_meta_controller_is_a_diagram_of_adapter_and_mpc():
    from drake_metaloco.blocks.controllers.meta_adapter import MetaController

    built = make_controller("meta:four_conditions")
    meta = MetaController(built.adapter.meta_model, built.mpc.config, built.adapter.config)
    assert meta.get_name() == "meta_controller" and meta.robot.name == "spotmicro"
    assert meta.GetSubsystemByName("meta_adapter") is meta.adapter
    assert meta.GetSubsystemByName("mpc") is meta.mpc
    names = [meta.get_output_port(i).get_name() for i in range(meta.num_output_ports())]
    assert names == ["desired_joint_positions", "condition_likelihoods"]
    assert str(next(meta.mpc.model.parameters()).device) == "cpu"


def _random_actions(controller, steps: int) -> np.ndarray:
    from pydrake.systems.analysis import Simulator

    context = controller.CreateDefaultContext()
    controller.GetInputPort("observation").FixValue(context, np.zeros(34))
    controller.GetInputPort("commanded_forward_velocity").FixValue(context, [0.5])
    simulator = Simulator(controller, context)
    actions = []
    for step in range(steps):
        simulator.AdvanceTo(0.02 * step + 1e-9)
        actions.append(controller.GetOutputPort("desired_joint_positions").Eval(context).copy())
    return np.asarray(actions)


def test_the_random_controller_is_constrained_by_default_and_keeps_to_its_box():
    from drake_metaloco.blocks.controllers.simple import RandomController
    from drake_metaloco.robots import robot_description

    nominal = robot_description().nominal_joint_positions()
    boxed = _random_actions(RandomController(action_half_range=(0.05, 0.05, 0.05)), 30)
    assert np.all(np.abs(boxed - nominal) <= 0.05 + 1e-6)
    assert np.abs(boxed - nominal).max() > 0.04  # the box, not a narrower one
    steps = np.abs(np.diff(_random_actions(RandomController(), 30), axis=0))
    assert steps.max() <= 8.0 * 0.02 + 1e-6  # the servo's 8 rad/s, in the default box
    wild = _random_actions(RandomController(constrained=False), 30)
    assert np.abs(np.diff(wild, axis=0)).max() > 8.0 * 0.02


def test_an_unknown_controller_lists_every_kind():
    with pytest.raises(ControllerError) as refused:
        make_controller("walk")
    assert str(refused.value).endswith(
        "valid controllers: stand, random, random_unconstrained, "
        "expert:NAME|PATH[?PLANNER_OR_MPC_OPTION=VALUE&...], "
        "meta:NAME|PATH[?ADAPTER_OR_PLANNER_OPTION=VALUE&...], "
        "any_leg[?four_legged=LEG&DETECTOR_PLANNER_OR_MPC_OPTION=VALUE&...], "
        "adaptive[?OPTION=VALUE&...] (any_leg?meta=four_conditions&fault_aware=true&"
        "fault_stance=true&blocked_knee_offset_rad=0.27)"
    )


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "is missing (the model's planner and settings)"),
        (b"\xff\xfe", "is not a text file (JSON in UTF-8)"),
        (b"{mpc: 1", "is not valid JSON: "),
        (b"[1, 2]", "must hold a mapping, got list"),
        (b'{"mpc": {}}', "has no adaptation field"),
    ],
)
def test_a_model_folders_settings_file_is_read_or_refused_by_name(tmp_path, content, message):
    from drake_metaloco.blocks.controllers.registry import read_model_settings

    path = tmp_path / "meta.json"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ValueError) as refused:
        read_model_settings(path, ("mpc", "adaptation"))
    assert str(refused.value).startswith(f"{path} {message}")
    path.write_text('{"mpc": {}, "adaptation": {}}')
    assert read_model_settings(path, ("mpc", "adaptation")) == {"mpc": {}, "adaptation": {}}
