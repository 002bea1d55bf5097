"""The walking reward and the fall test."""

import dataclasses
import math

import pytest
import torch

from drake_metaloco.learning import StateIndices, WalkingReward, fallen

# A layout like the robot's: 24 joint entries, then roll, pitch, yaw, rates, velocities, height.
STATE_NAMES = (
    *[f"joint_{i}" for i in range(24)],
    *("roll", "pitch", "yaw", "roll_rate", "pitch_rate", "yaw_rate"),
    *("forward_velocity", "lateral_velocity", "vertical_velocity", "height"),
)
STATE_DIM = len(STATE_NAMES)
INDICES = StateIndices.from_names(STATE_NAMES)


def upright_state(forward_velocity=0.5, height=0.1855) -> torch.Tensor:
    state = torch.zeros(STATE_DIM)
    state[INDICES.forward_velocity] = forward_velocity
    state[INDICES.height] = height
    return state


def test_indices_from_names():
    expected = StateIndices(forward_velocity=30, height=33, roll=24, pitch=25, yaw=26)
    assert expected == INDICES
    assert INDICES.max_index() < STATE_DIM
    with pytest.raises(ValueError, match="height"):
        StateIndices.from_names(STATE_NAMES[:-1])


def test_a_state_on_every_target_earns_the_sum_of_the_weights():
    reward = WalkingReward(INDICES)
    assert reward.max_reward == pytest.approx(1 + 1 + 3 + 3 + 1)
    assert float(reward(upright_state(), 0.5)) == pytest.approx(reward.max_reward)


def test_the_authors_reward_is_the_special_case_with_unit_weights_and_scales():
    authors = WalkingReward(INDICES, roll_weight=1.0, pitch_weight=1.0, height_scale=1.0)
    states = torch.randn(7, 4, STATE_DIM, generator=torch.Generator().manual_seed(0))
    by_hand = (
        torch.exp(-((states[..., 30] - 0.5) ** 2))
        + torch.exp(-((states[..., 33] - 0.1855) ** 2))
        + torch.exp(-(states[..., 24] ** 2))
        + torch.exp(-(states[..., 25] ** 2))
        + torch.exp(-(states[..., 26] ** 2))
    )
    torch.testing.assert_close(authors(states, 0.5), by_hand)


def test_height_scale_makes_centimetres_matter():
    reward = WalkingReward(INDICES)
    low = float(reward(upright_state(height=0.1855 - 0.03), 0.5))
    assert reward.max_reward - low == pytest.approx(1 - math.exp(-1), rel=1e-4)


def test_commanded_velocity_can_be_a_tensor_per_row_and_change_every_call():
    reward = WalkingReward(INDICES)
    states = upright_state(forward_velocity=0.2).expand(3, -1)
    commands = torch.tensor([0.2, 0.7, -0.3])
    values = reward(states, commands)
    expected = [reward.max_reward - (1 - math.exp(-((0.2 - c) ** 2))) for c in commands.tolist()]
    torch.testing.assert_close(values, torch.tensor(expected))
    assert float(reward(states[0], 0.2)) > float(reward(states[0], 0.7))


def test_fallen_beyond_a_quarter_turn_of_roll_or_pitch():
    states = upright_state().expand(4, -1).clone()
    states[1, INDICES.roll] = 0.8  # > pi/4
    states[2, INDICES.pitch] = -0.8
    states[3, INDICES.roll] = 0.7
    assert fallen(states, INDICES).tolist() == [False, True, True, False]
    reward = WalkingReward(INDICES)
    assert reward.fallen(states).tolist() == [False, True, True, False]
    _, upright = reward.reward_and_upright(states, 0.5)
    assert upright.tolist() == [True, False, False, True]


def test_weights_are_configurable_and_validated():
    only_velocity = WalkingReward(
        INDICES,
        height_weight=0.0,
        roll_weight=0.0,
        pitch_weight=0.0,
        yaw_weight=0.0,
        velocity_scale=0.1,
    )
    assert float(only_velocity(upright_state(forward_velocity=0.4), 0.5)) == pytest.approx(
        math.exp(-1.0), rel=1e-5
    )
    with pytest.raises(ValueError, match="height_scale"):
        WalkingReward(INDICES, height_scale=0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        only_velocity.roll_weight = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="entries"):
        WalkingReward(INDICES)(torch.zeros(5, 10), 0.5)


def test_indices_are_found_by_name_in_any_layout():
    shuffled = ("yaw", "height", "x", "pitch", "forward_velocity", "roll")
    assert StateIndices.from_names(shuffled) == StateIndices(
        forward_velocity=4, height=1, roll=5, pitch=3, yaw=0
    )
    assert StateIndices.from_names(STATE_NAMES) == INDICES
    with pytest.raises(ValueError, match=r"^the state layout has no height, yaw$"):
        StateIndices.from_names(("forward_velocity", "roll", "pitch"))


def test_a_tilt_of_exactly_the_limit_is_upright():
    states = upright_state().expand(3, -1).clone()
    states[0, INDICES.roll] = math.pi / 4
    states[1, INDICES.pitch] = -math.pi / 4
    states[2, INDICES.pitch] = math.pi / 4 + 1e-4
    assert fallen(states, INDICES).tolist() == [False, False, True]
    _, upright = WalkingReward(INDICES).reward_and_upright(states, 0.5)
    assert upright.tolist() == [True, True, False]


def test_the_fall_test_uses_the_rewards_own_tilt():
    state = upright_state()
    state[INDICES.roll] = 0.4
    assert bool(WalkingReward(INDICES, fall_tilt=0.3).fallen(state))
    assert not bool(WalkingReward(INDICES).fallen(state))


def test_states_one_entry_short_are_refused_by_count():
    with pytest.raises(ValueError, match=r"^states have 33 entries; the indices need 34$"):
        WalkingReward(INDICES)(torch.zeros(2, 33), 0.5)


def test_float32_and_float64_states_each_get_their_own_constants():
    reward = WalkingReward(INDICES)
    single = reward(upright_state(0.4), 0.5)
    double = reward(upright_state(0.4).double(), 0.5)
    assert single.dtype == torch.float32 and double.dtype == torch.float64
    assert float(double) == pytest.approx(float(single), rel=1e-6)
