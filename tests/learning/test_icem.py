"""iCEM: coloured noise of the requested spectrum, fewer model rows than CEM for the same
optimum, carried-over elites shifted and projected inside the limits."""

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from test_planner import TOY_INDICES, VELOCITY_ONLY, toy_sampler
from test_sampling import POSITION_TOLERANCE, limit_violations, viable_problems

from drake_metaloco.learning import CrossEntropyPlanner, WalkingReward
from drake_metaloco.learning.planning.colored_noise import colored_noise
from drake_metaloco.learning.planning.icem import ICEMPlanner


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_colored_noise_has_the_requested_spectrum_and_unit_variance(beta):
    noise = colored_noise(beta, (4000, 256), generator=torch.Generator().manual_seed(0))
    assert float(noise.var()) == pytest.approx(1.0, abs=0.03)
    power = (torch.fft.rfft(noise, dim=-1).abs() ** 2).mean(dim=0)[1:].double().numpy()
    frequencies = np.fft.rfftfreq(256)[1:]
    slope = np.polyfit(np.log(frequencies), np.log(power), 1)[0]
    assert slope == pytest.approx(-beta, abs=0.1)


def _position_model(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """The 'velocity' entry is the mean of the joint targets: all 12 must move together."""
    next_state = state.clone()
    next_state[..., 0] = action.mean(dim=-1)
    return next_state


def _best_return(planner, seed: int) -> float:
    planner.reset(seed)
    planner.plan(torch.zeros(5), torch.zeros(3, 12), 0.3)
    return planner.last_predicted_return


def test_icem_finds_the_optimum_with_fewer_model_rows_than_cem():
    # Optimum: every step at velocity 0.3; the reward is 1 per step at the command.
    reward = VELOCITY_ONLY
    sampler = toy_sampler(12)
    icem = ICEMPlanner(_position_model, reward, sampler, population=40, iterations=3, horizon=8)
    cem = CrossEntropyPlanner(
        _position_model, reward, sampler, population=100, iterations=4, horizon=8
    )
    assert icem.model_evaluations_per_step * 2.5 < cem.model_evaluations_per_step
    icem_returns = [_best_return(icem, seed) for seed in range(8)]
    cem_returns = [_best_return(cem, seed) for seed in range(8)]
    optimum = 8.0 * float(reward(torch.tensor([0.3, 0, 0, 0, 0]), 0.3))
    # The velocity limit keeps the first steps from 0.3: both stay below the optimum.
    assert max(icem_returns) <= optimum + 1e-6
    assert np.mean(icem_returns) >= np.mean(cem_returns) - 0.05, (icem_returns, cem_returns)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(viable_problems())
def test_icem_candidates_and_carried_elites_obey_every_limit(problem):
    sampler, history, seed = problem
    model = lambda state, action: state  # noqa: E731 (the returns do not matter here)
    reward = WalkingReward(indices=TOY_INDICES)
    planner = ICEMPlanner(
        model, reward, sampler, population=30, iterations=2, horizon=12, seed=seed
    )
    mean = history[-1].expand(12, -1)
    std = torch.full((12, sampler.action_dim), 0.5)
    sequences = planner._colored_sequences(mean, std, 30, history)
    violations = limit_violations(sampler, history, sequences)
    assert violations["box"] <= 0.0
    assert max(violations[k] for k in ("velocity", "acceleration", "jerk")) <= POSITION_TOLERANCE
    planner.plan(torch.zeros(5), history, 0.3)
    warm = planner.warm_start
    assert warm.shape == (1 + planner.num_kept, 12, sampler.action_dim)
    # At the next step the history has moved by the chosen action; the kept elites are
    # shifted by one step and projected onto the new limits.
    next_history = torch.cat((history[1:], warm[1:2, 0])) if planner.num_kept else history
    _, carried = planner._warm(next_history)
    if planner.num_kept:
        shifted = torch.cat((warm[1:, 1:], warm[1:, -1:]), dim=1)
        np.testing.assert_allclose(
            carried, planner.shifted_elites_projected(shifted, next_history), atol=1e-6
        )
        violations = limit_violations(sampler, next_history, carried)
        assert violations["box"] <= 0.0
        assert (
            max(violations[k] for k in ("velocity", "acceleration", "jerk")) <= POSITION_TOLERANCE
        )


def test_icem_budget_counts_every_candidate():
    planner = ICEMPlanner(
        _position_model,
        WalkingReward(indices=TOY_INDICES),
        toy_sampler(12),
        population=100,
        iterations=3,
        horizon=10,
    )
    assert planner.populations == [100, 80, 64]
    assert planner.num_elites == 10 and planner.num_kept == 3
    assert planner.model_evaluations_per_step == (100 + 80 + 64 + 3 * 3 + 1) * 10
