"""Each planner's `plan` against the algorithm its docstring states, written out here step by
step on the same random draws: CEM (elites, best sequence, momentum, biased std with a
floor, the elite mean's first action), MPPI (softmax weights) and random shooting; the
latent reaching the model; the planners' option checks."""

import math

import numpy as np
import pytest
import torch

from drake_metaloco.learning import (
    ConstrainedActionSampler,
    CrossEntropyPlanner,
    MPPIPlanner,
    RandomShootingPlanner,
    StateIndices,
    WalkingReward,
    rollout_returns,
)

ACTION_DIM = 2
TOY = StateIndices(forward_velocity=0, height=1, roll=2, pitch=3, yaw=4)
VELOCITY = WalkingReward(
    indices=TOY,
    velocity_scale=0.1,
    height_weight=0.0,
    roll_weight=0.0,
    pitch_weight=0.0,
    yaw_weight=0.0,
)
COMMAND = 0.3
# The last three actions, oldest first; each row differs, so holding "the last" is checkable.
HISTORY = torch.tensor([[0.0, 0.05], [0.05, 0.1], [0.1, 0.12]])


def latent_model(state, action, latent=None):
    """Forward velocity = the mean action, shifted by the latent's first entry if given."""
    next_state = state.clone()
    next_state[..., 0] = action.mean(dim=-1) + (0.0 if latent is None else float(latent[0]))
    return next_state


def sampler() -> ConstrainedActionSampler:
    return ConstrainedActionSampler(np.full(ACTION_DIM, -0.5), np.full(ACTION_DIM, 0.5))


def draws(planner, count: int, mean, std, generator):
    """`_noisy_sequences` as its docstring says: Gaussian around the mean, projected."""
    noise = torch.randn((planner.horizon, count, ACTION_DIM), generator=generator)
    raw = (mean.unsqueeze(1) + noise * std.unsqueeze(1)).transpose(0, 1)
    return planner.sampler.project(raw, HISTORY)


def returns_of(planner, sequences, latent):
    return rollout_returns(
        latent_model, planner.reward, torch.zeros(5), sequences, COMMAND, latent=latent
    )


def reference_cem(planner, latent=None, warm_start=None, momentum=0.0, mean_elites=False):
    generator = torch.Generator().manual_seed(11)
    if warm_start is None:
        mean = HISTORY[-1].expand(planner.horizon, -1).clone()
    else:
        mean = torch.cat((warm_start[1:], warm_start[-1:]))
    std = planner.initial_std
    best_return, best_action = -math.inf, mean[0]
    for _ in range(planner.iterations):
        sequences = draws(planner, planner.population, mean, std, generator)
        returns = returns_of(planner, sequences, latent)
        order = torch.topk(returns, planner.num_elites).indices  # the best, best first
        elites = sequences[order]
        if float(returns[order[0]]) > best_return:
            best_return, best_action = float(returns[order[0]]), sequences[order[0], 0]
        mean = momentum * mean + (1.0 - momentum) * elites.mean(dim=0)
        std = torch.clamp(elites.std(dim=0, unbiased=False), min=planner.std_floor)
    if mean_elites:
        low, high = planner.sampler.feasible_interval(HISTORY)
        return torch.minimum(torch.maximum(mean[0], low), high), mean
    return best_action, mean


def cem(reward=VELOCITY, **options):
    options = {"population": 12, "iterations": 3, "horizon": 4} | options
    return CrossEntropyPlanner(latent_model, reward, sampler(), **options)


def plan(planner, latent=None):
    planner.generator.manual_seed(11)
    return planner.plan(torch.zeros(5), HISTORY, COMMAND, latent=latent)


@pytest.mark.parametrize(
    "options",
    [{}, {"momentum": 0.3}, {"return_mean_elites": True}, {"elite_fraction": 0.5}],
    ids=["plain", "momentum", "mean of the elites", "half elites"],
)
@pytest.mark.parametrize("latent", [None, torch.tensor([0.2])], ids=["no latent", "latent"])
def test_cem_plans_as_its_algorithm_says(options, latent):
    planner = cem(**options)
    expected_action, expected_mean = reference_cem(
        planner,
        latent,
        momentum=options.get("momentum", 0.0),
        mean_elites=options.get("return_mean_elites", False),
    )
    action = plan(planner, latent)
    assert torch.allclose(action, expected_action, atol=1e-6)
    assert torch.allclose(planner.warm_start, expected_mean, atol=1e-6)


def test_cem_shifts_its_warm_start_and_keeps_the_first_best_of_equal_returns():
    # Every sequence earns the same: the best stays the first iteration's first elite.
    flat = WalkingReward(
        indices=TOY, velocity_weight=0.0, height_weight=0.0, roll_weight=0.0, pitch_weight=0.0
    )
    planner = cem(flat)
    warm = torch.linspace(-0.2, 0.2, 4 * ACTION_DIM).reshape(4, ACTION_DIM)
    planner.warm_start = warm.clone()
    expected_action, expected_mean = reference_cem(planner, warm_start=warm)
    assert torch.allclose(plan(planner), expected_action, atol=1e-6)
    assert torch.allclose(planner.warm_start, expected_mean, atol=1e-6)


def test_the_mean_of_the_elites_is_clipped_into_the_first_steps_interval():
    # A warm start far outside the box, kept at 90 % by the momentum, pulls the mean out.
    planner = cem(return_mean_elites=True, momentum=0.9, iterations=1)
    planner.warm_start = torch.full((4, ACTION_DIM), 5.0)
    action = plan(planner)
    low, high = planner.sampler.feasible_interval(HISTORY)
    assert torch.all(action <= high + 1e-7) and torch.all(action >= low - 1e-7)
    assert torch.any(action == high)
    planner.warm_start = torch.full((4, ACTION_DIM), -5.0)
    assert torch.any(plan(planner) == low)


def test_a_warm_start_of_float64_plans_as_float32():
    planner = cem()
    warm = np.linspace(-0.2, 0.2, 4 * ACTION_DIM).reshape(4, ACTION_DIM)
    planner.warm_start = warm
    from_float64 = plan(planner)
    planner.warm_start = torch.as_tensor(warm, dtype=torch.float32)
    assert from_float64.dtype == torch.float32
    assert torch.equal(from_float64, plan(planner))


def test_with_no_finite_return_cem_holds_the_last_action():
    class Hopeless(WalkingReward):
        def reward_and_upright(self, states, command):
            rewards = torch.full(states.shape[:-1], -math.inf)
            return rewards, torch.ones_like(rewards, dtype=torch.bool)

    planner = cem(Hopeless(indices=TOY))
    assert torch.equal(plan(planner), HISTORY[-1])


def test_cem_defaults_and_its_std():
    planner = cem()
    assert planner.return_mean_elites is False
    box = planner.sampler.upper - planner.sampler.lower
    assert torch.allclose(planner.initial_std, (box / 4.0).expand(4, -1))
    assert torch.allclose(cem(initial_std=0.2).initial_std, torch.full((4, ACTION_DIM), 0.2))
    assert torch.allclose(cem(initial_std=0.01).initial_std, torch.full((4, ACTION_DIM), 0.05))
    assert cem(population=10, elite_fraction=0.1).num_elites == 2  # never fewer than two
    assert cem(population=40, elite_fraction=0.1).num_elites == 4


def test_cem_refuses_what_it_cannot_run():
    assert cem(population=2, iterations=1).population == 2
    for options in ({"population": 1}, {"iterations": 0}):
        with pytest.raises(ValueError, match=r"^need population >= 2 and iterations >= 1$"):
            cem(**options)
    assert cem(elite_fraction=1.0).num_elites == 12
    for fraction in (0.0, 1.5):
        with pytest.raises(ValueError, match=r"^elite_fraction must be in \(0, 1\], got"):
            cem(elite_fraction=fraction)
    assert cem(momentum=0.0).momentum == 0.0
    for momentum in (1.0, 1.5):
        with pytest.raises(ValueError, match=r"^momentum must be in \[0, 1\), got"):
            cem(momentum=momentum)


def mppi(**options):
    options = {"num_sequences": 16, "iterations": 2, "horizon": 4} | options
    return MPPIPlanner(latent_model, VELOCITY, sampler(), **options)


@pytest.mark.parametrize("latent", [None, torch.tensor([0.2])], ids=["no latent", "latent"])
def test_mppi_plans_a_softmax_weighted_mean(latent):
    planner = mppi()
    generator = torch.Generator().manual_seed(11)
    mean = HISTORY[-1].expand(4, -1).clone()
    std = torch.full((4, ACTION_DIM), 0.05)  # the default noise
    for _ in range(2):
        sequences = draws(planner, 16, mean, std, generator)
        returns = returns_of(planner, sequences, latent)
        weights = torch.exp((returns - returns.max()) / 0.5)  # the default temperature
        mean = (weights[:, None, None] * sequences).sum(dim=0) / weights.sum()
    assert torch.allclose(plan(planner, latent), mean[0], atol=1e-6)
    assert planner.last_predicted_return == pytest.approx(float(returns.max()), abs=1e-6)


def test_mppi_refuses_what_it_cannot_run():
    assert mppi(num_sequences=1).num_sequences == 1
    for options in ({"num_sequences": 0}, {"iterations": 0}, {"temperature": 0.0}):
        with pytest.raises(
            ValueError, match=r"^need num_sequences >= 1, iterations >= 1 and temperature > 0$"
        ):
            mppi(**options)


@pytest.mark.parametrize("latent", [None, torch.tensor([0.2])], ids=["no latent", "latent"])
def test_random_shooting_takes_the_best_of_its_sequences(latent):
    planner = RandomShootingPlanner(latent_model, VELOCITY, sampler(), num_sequences=30, horizon=4)
    generator = torch.Generator().manual_seed(11)
    sequences = planner.sampler.sample(HISTORY, 30, 4, generator)
    returns = returns_of(planner, sequences, latent)
    assert torch.equal(plan(planner, latent), sequences[int(torch.argmax(returns)), 0])


def test_random_shooting_needs_a_sequence():
    assert RandomShootingPlanner(latent_model, VELOCITY, sampler(), num_sequences=1)
    with pytest.raises(ValueError, match=r"^num_sequences must be at least 1, got 0$"):
        RandomShootingPlanner(latent_model, VELOCITY, sampler(), num_sequences=0)
