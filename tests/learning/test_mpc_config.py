"""The MPC's settings (learning/planning/mpc_config.py): their checks name the field and the
caller's place, overrides keep or drop the planner's options, and the planner made from
them is the one they describe."""

import math

import numpy as np
import pytest
import torch

from drake_metaloco.learning import ForwardModel, ForwardModelConfig, StateIndices
from drake_metaloco.learning.planning.mpc_config import (
    MAX_MODEL_ROWS_PER_STEP,
    MpcConfig,
    joint_angles_or_none,
    make_mpc_planner,
    make_reward,
    with_planner_overrides,
)

INDICES = StateIndices(forward_velocity=30, height=33, roll=24, pitch=25, yaw=26)
LOWER, UPPER = np.full(12, -0.3), np.full(12, 0.3)


def test_each_field_is_checked_and_named_with_the_callers_place():
    with pytest.raises(ValueError, match=r"unknown recipe\.mpc setting\(s\) bogus"):
        MpcConfig.from_dict({"bogus": 1}, where="recipe.mpc")
    with pytest.raises(ValueError, match=r"^recipe\.mpc\.constrained must be"):
        MpcConfig.from_dict({"constrained": "yes"}, where="recipe.mpc")
    for name in ("control_period_s", "max_velocity", "max_acceleration", "max_jerk"):
        with pytest.raises(ValueError, match=rf"mpc\.{name}"):
            MpcConfig.from_dict({name: 0.0})
        assert getattr(MpcConfig.from_dict({name: 0.5}), name) == 0.5


def test_after_a_loss_the_box_is_the_stance_and_the_limits_scale_by_at_least_one():
    stance = tuple(np.linspace(-0.5, 0.5, 12))
    config = MpcConfig.from_dict({"stance_after_loss": stance, "acceleration_scale_after_loss": 2})
    after = config.after_loss()
    assert after.nominal_joint_positions == stance and config.nominal_joint_positions is None
    assert (after.max_velocity, after.max_acceleration, after.max_jerk) == (8.0, 160.0, 32000.0)
    assert MpcConfig.from_dict({"stance_after_loss": stance}).after_loss().max_jerk == 8000.0
    for scale in (0.5, 10.5):
        with pytest.raises(ValueError, match=r"mpc\.acceleration_scale_after_loss must be in"):
            MpcConfig.from_dict({"acceleration_scale_after_loss": scale})
    with pytest.raises(ValueError, match="not told of a loss"):
        MpcConfig().after_loss()


@pytest.mark.parametrize("half_range", [[0.1, 0.0, 0.2], [0.1, math.inf, 0.2], ["a", "b", "c"]])
def test_the_box_needs_a_positive_finite_half_width_per_joint_of_a_leg(half_range):
    with pytest.raises(ValueError, match="action_half_range needs 3 positive numbers"):
        MpcConfig.from_dict({"action_half_range": half_range})


def test_joint_angles_must_be_numbers():
    with pytest.raises(ValueError, match="a stance needs 12 finite joint angles"):
        joint_angles_or_none(["a"] * 12, "a stance")
    assert joint_angles_or_none(None, "a stance") is None


def test_one_joint_per_leg_is_a_robot_too():
    config = MpcConfig.from_dict({"action_half_range": [0.2]}, num_joints=4, joints_per_leg=1)
    assert config.action_half_range == (0.2,)
    with pytest.raises(ValueError) as refused:
        MpcConfig.from_dict({}, num_joints=0, joints_per_leg=3)
    assert str(refused.value) == (
        "joint counts must be positive, whole legs' worth, "
        "got {'num_joints': 0, 'joints_per_leg': 3}"
    )


def test_overrides_keep_the_planners_options_or_start_another_from_its_defaults():
    config = MpcConfig()  # CEM 250 x 4, horizon 10
    longer = with_planner_overrides(config, {"horizon": 20})
    assert longer.planner == "cem"
    assert longer.planner_options == {"population": 250, "iterations": 4, "horizon": 20}
    other = with_planner_overrides(config, {"planner": "icem", "population": 64})
    assert other.planner == "icem" and other.planner_options == {"population": 64}
    assert with_planner_overrides(config, {}) is config


def test_the_reward_is_the_configs():
    config = MpcConfig(reward_options={"roll_weight": 7.0})
    assert make_reward(config, INDICES).roll_weight == 7.0


def _model() -> ForwardModel:
    torch.manual_seed(0)
    return ForwardModel(ForwardModelConfig(state_dim=34, action_dim=12))


def test_the_planner_is_seeded_as_asked_and_on_the_cpu_by_default():
    model, config = _model(), MpcConfig(planner_options={"population": 20, "iterations": 2})
    state, history = torch.zeros(34), torch.zeros(3, 12)
    default = make_mpc_planner(model, config, LOWER, UPPER, indices=INDICES)
    assert default.device == torch.device("cpu")
    seeded = make_mpc_planner(model, config, LOWER, UPPER, indices=INDICES, seed=5)
    again = make_mpc_planner(model, config, LOWER, UPPER, indices=INDICES, seed=5)
    zero = make_mpc_planner(model, config, LOWER, UPPER, indices=INDICES, seed=0)
    action, from_zero = seeded.plan(state, history, 0.5), zero.plan(state, history, 0.5)
    assert torch.equal(action, again.plan(state, history, 0.5))
    assert torch.equal(default.plan(state, history, 0.5), from_zero)
    assert not torch.equal(action, from_zero)


def test_a_step_of_at_most_a_million_model_rows_is_made():
    model = _model()
    population = MAX_MODEL_ROWS_PER_STEP // 40  # x 4 iterations x horizon 10
    config = MpcConfig(planner_options={"population": population, "iterations": 4})
    assert make_mpc_planner(model, config, LOWER, UPPER, indices=INDICES)
    config = MpcConfig(planner_options={"population": population + 1, "iterations": 4})
    with pytest.raises(ValueError, match=r"make 1000040 model rows per step; at most 1000000$"):
        make_mpc_planner(model, config, LOWER, UPPER, indices=INDICES)
