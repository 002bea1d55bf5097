"""Planners on toy models whose best action is known, and on an untrained forward model."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from drake_metaloco.learning import (
    PLANNERS,
    ConstrainedActionSampler,
    CrossEntropyPlanner,
    ForwardModel,
    ForwardModelConfig,
    MPPIPlanner,
    RandomShootingPlanner,
    StateIndices,
    WalkingReward,
    make_planner,
    rollout_returns,
)

# Toy state: (forward velocity, height, roll, pitch, yaw).
TOY_INDICES = StateIndices(forward_velocity=0, height=1, roll=2, pitch=3, yaw=4)
VELOCITY_ONLY = WalkingReward(
    indices=TOY_INDICES,
    velocity_scale=0.1,
    height_weight=0.0,
    roll_weight=0.0,
    pitch_weight=0.0,
    yaw_weight=0.0,
)
# A 34-entry state with the reward's quantities where the robot's observation has them.
SPOTMICRO_LIKE = StateIndices(forward_velocity=30, height=33, roll=24, pitch=25, yaw=26)
SPOTMICRO_REWARD = WalkingReward(SPOTMICRO_LIKE)
ONE_PER_STEP = WalkingReward(
    indices=TOY_INDICES, velocity_weight=0.0, height_weight=0.0, roll_weight=0.0, pitch_weight=0.0
)


def velocity_is_first_action(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """A model in which the forward velocity (m/s) equals action coordinate 0 (rad)."""
    next_state = state.clone()
    next_state[..., 0] = action[..., 0]
    return next_state


def velocity_is_mean_action(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """A model that needs every coordinate to move together: velocity = their mean."""
    next_state = state.clone()
    next_state[..., 0] = action.mean(dim=-1)
    return next_state


def tips_over_at_rate_of_first_action(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    next_state = state.clone()
    next_state[..., 2] = state[..., 2] + action[..., 0]
    return next_state


def toy_sampler(action_dim: int) -> ConstrainedActionSampler:
    return ConstrainedActionSampler(np.full(action_dim, -0.5), np.full(action_dim, 0.5))


def run_closed_loop(planner, model, reward, steps, command, action_dim):
    """Act with the planner in a world that is the model itself; returns actions, rewards."""
    state = torch.zeros(5)
    history = torch.zeros(3, action_dim)
    actions, rewards = [], []
    for _ in range(steps):
        action = planner.plan(state, history, command)
        state = model(state, action)
        history = torch.cat((history[1:], action.unsqueeze(0)))
        actions.append(action)
        rewards.append(float(reward(state, command)))
    return torch.stack(actions), rewards


def test_random_shooting_returns_the_first_action_of_the_best_sequence():
    sampler = toy_sampler(2)
    planner = RandomShootingPlanner(
        velocity_is_first_action, VELOCITY_ONLY, sampler, num_sequences=64, horizon=5, seed=7
    )
    history = torch.tensor([[0.0, 0.0], [0.01, 0.0], [0.02, 0.0]])
    action = planner.plan(torch.zeros(5), history, 0.3)
    sequences = sampler.sample(history, 64, 5, torch.Generator().manual_seed(7))
    returns = rollout_returns(
        velocity_is_first_action, VELOCITY_ONLY, torch.zeros(5), sequences, 0.3
    )
    best = int(torch.argmax(returns))
    assert torch.equal(action, sequences[best, 0])
    assert planner.last_predicted_return == pytest.approx(float(returns[best]))


@pytest.mark.parametrize("name", sorted(PLANNERS))
@pytest.mark.parametrize("command", [0.3, -0.2])
def test_planners_push_the_velocity_coordinate_to_the_command(name, command):
    options = {
        "random_shooting": {"num_sequences": 200},
        "cem": {"population": 50, "iterations": 4},
        "mppi": {"num_sequences": 200, "temperature": 0.1},
        "icem": {"population": 40, "iterations": 3},
    }[name]
    planner = make_planner(
        name,
        model=velocity_is_first_action,
        reward=VELOCITY_ONLY,
        sampler=toy_sampler(2),
        horizon=5,
        seed=0,
        **options,
    )
    actions, _ = run_closed_loop(
        planner, velocity_is_first_action, VELOCITY_ONLY, 25, command, action_dim=2
    )
    assert abs(float(actions[-5:, 0].mean()) - command) < 0.03, actions[:, 0]


def test_cem_beats_or_matches_random_shooting_at_equal_budget():
    # Twelve coordinates must move together: random sequences average each other out.
    sampler = toy_sampler(12)
    reward = dataclasses.replace(VELOCITY_ONLY, velocity_scale=0.3)
    planned = {"random_shooting": [], "cem": []}
    achieved = {"random_shooting": [], "cem": []}
    for seed in range(4):
        planners = {
            "random_shooting": RandomShootingPlanner(
                velocity_is_mean_action, reward, sampler, num_sequences=200, horizon=5
            ),
            "cem": CrossEntropyPlanner(
                velocity_is_mean_action, reward, sampler, population=50, iterations=4, horizon=5
            ),
        }
        assert len({p.model_evaluations_per_step for p in planners.values()}) == 1
        for name, planner in planners.items():
            planner.reset(seed)
            planner.plan(torch.zeros(5), torch.zeros(3, 12), 0.25)
            planned[name].append(planner.last_predicted_return)
            planner.reset(seed)
            _, rewards = run_closed_loop(planner, velocity_is_mean_action, reward, 12, 0.25, 12)
            achieved[name].append(sum(rewards))
    assert np.mean(planned["cem"]) >= np.mean(planned["random_shooting"]), planned
    assert np.mean(achieved["cem"]) >= np.mean(achieved["random_shooting"]), achieved


def test_rollout_stops_crediting_reward_after_a_predicted_fall():
    # Roll grows by the first action each step; reward is 1 per step while upright.
    sequences = torch.zeros(2, 5, 1)
    sequences[0, :, 0] = 0.3  # roll 0.3, 0.6, 0.9 > pi/4: fallen from the third step on
    sequences[1, :, 0] = 0.1  # roll reaches 0.5: never falls
    state = torch.zeros(5)
    model = tips_over_at_rate_of_first_action
    returns = rollout_returns(model, ONE_PER_STEP, state, sequences, 0.0)
    torch.testing.assert_close(returns, torch.tensor([2.0, 5.0]))
    # The fall ends the roll-out even if the model later predicts upright states.
    sequences[0, 3:, 0] = -0.5  # roll back to 0.4, -0.1
    returns = rollout_returns(model, ONE_PER_STEP, state, sequences, 0.0)
    assert float(returns[0]) == pytest.approx(2.0)
    everything = rollout_returns(
        model, ONE_PER_STEP, state, sequences, 0.0, stop_at_predicted_fall=False
    )
    torch.testing.assert_close(everything, torch.tensor([5.0, 5.0]))
    discounted = rollout_returns(model, ONE_PER_STEP, state, sequences, 0.0, discount=0.5)
    assert float(discounted[1]) == pytest.approx(sum(0.5**step for step in range(5)))


def test_budgets_and_the_factory():
    sampler = toy_sampler(2)
    common = {"model": velocity_is_first_action, "reward": VELOCITY_ONLY, "sampler": sampler}
    assert make_planner("random_shooting", **common).model_evaluations_per_step == 10_000
    assert make_planner("cem", **common).model_evaluations_per_step == 4 * 250 * 10
    assert make_planner("mppi", **common).model_evaluations_per_step == 1000 * 10
    with pytest.raises(ValueError, match="cem, mppi, random_shooting"):
        make_planner("gradient_descent", **common)
    with pytest.raises(ValueError, match="horizon"):
        make_planner("cem", horizon=0, **common)


def spotmicro_problem(seed=0):
    torch.manual_seed(seed)
    model = ForwardModel(ForwardModelConfig(34, 12, hidden_sizes=(32, 32))).eval()
    lower = np.tile([-0.1, 0.4, -1.2], 4)
    upper = np.tile([0.1, 0.8, -0.8], 4)
    sampler = ConstrainedActionSampler(lower, upper)
    state = torch.zeros(34)
    state[33] = 0.18
    return model, sampler, state, sampler.hold_history((lower + upper) / 2)


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_planned_actions_obey_the_limits_with_a_forward_model(name):
    model, sampler, state, history = spotmicro_problem()
    sizes = {
        "random_shooting": {"num_sequences": 40},
        "cem": {"population": 20},
        "icem": {"population": 20},
    }
    planner = make_planner(
        name, model=model, reward=SPOTMICRO_REWARD, sampler=sampler, horizon=4,
        **sizes.get(name, {"num_sequences": 40}),
    )  # fmt: skip
    actions = [history[i] for i in range(3)]
    for _ in range(20):
        action = planner.plan(state, torch.stack(actions[-3:]), 0.5)
        assert action.shape == (12,)
        actions.append(action)
        state = model(state, action).detach()
    trajectory = torch.stack(actions).double()
    dt = sampler.dt
    assert bool((trajectory >= sampler.lower.double()).all())
    assert bool((trajectory <= sampler.upper.double()).all())
    assert float(trajectory.diff(dim=0).abs().max()) <= 8.0 * dt + 1e-6
    assert float(trajectory.diff(n=2, dim=0).abs().max()) <= 80.0 * dt**2 + 1e-6
    assert float(trajectory.diff(n=3, dim=0).abs().max()) <= 8000.0 * dt**3 + 1e-6


def test_folded_roll_outs_match_the_plain_model():
    model, sampler, state, history = spotmicro_problem()
    sequences = sampler.sample(history, 30, 6, torch.Generator().manual_seed(0))
    with torch.inference_mode():
        folded = rollout_returns(model, SPOTMICRO_REWARD, state, sequences, 0.5)
        plain = rollout_returns(lambda s, a: model(s, a), SPOTMICRO_REWARD, state, sequences, 0.5)
    torch.testing.assert_close(folded, plain, atol=1e-4, rtol=1e-5)


def test_seeds_reset_and_warm_starts():
    model, sampler, state, history = spotmicro_problem()
    cem = CrossEntropyPlanner(model, SPOTMICRO_REWARD, sampler, population=20, horizon=4, seed=3)
    first = cem.plan(state, history, 0.5)
    warm = cem.warm_start
    assert warm is not None and warm.shape == (4, 12)
    second = cem.plan(state, history, 0.5)
    cem.reset(seed=3)
    assert cem.warm_start is None
    assert torch.equal(cem.plan(state, history, 0.5), first)
    cem.warm_start = warm  # restoring a saved warm start reproduces the next step
    cem.generator.manual_seed(0)
    restored = cem.plan(state, history, 0.5)
    cem.warm_start = warm
    cem.generator.manual_seed(0)
    assert torch.equal(cem.plan(state, history, 0.5), restored)
    assert second.shape == (12,)
    with pytest.raises(ValueError, match="warm_start"):
        cem.warm_start = torch.zeros(3, 12)
        cem.plan(state, history, 0.5)
    shooting = RandomShootingPlanner(model, SPOTMICRO_REWARD, sampler, num_sequences=20, horizon=4)
    assert shooting.warm_start is None
    mppi = MPPIPlanner(model, SPOTMICRO_REWARD, sampler, num_sequences=20, horizon=4)
    mppi.plan(state, history, 0.5)
    assert mppi.warm_start.shape == (4, 12)
    assert math.isfinite(mppi.last_predicted_return)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_same_planners_run_on_cuda():
    model, sampler, state, history = spotmicro_problem()
    model = model.to("cuda")
    for name in sorted(PLANNERS):
        planner = make_planner(
            name, model=model, reward=SPOTMICRO_REWARD, sampler=sampler, device="cuda", horizon=4
        )
        action = planner.plan(state, history, 0.5)
        assert action.device.type == "cuda" and action.shape == (12,)
