"""iCEM: coloured noise of the requested spectrum, fewer model rows than CEM for the same
optimum, and what each of its parts does to the plan: the elites carried from the last
step, the elites kept between iterations, the mean as a candidate, momentum and the
noise exponent. Every test here runs `plan()`, i.e. `_plan`, the code production runs,
and watches the candidates it scores."""

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from test_planner import TOY_INDICES, VELOCITY_ONLY, toy_sampler, velocity_is_first_action
from test_sampling import POSITION_TOLERANCE, limit_violations, viable_problems

from drake_metaloco.learning import ConstrainedActionSampler, CrossEntropyPlanner, WalkingReward
from drake_metaloco.learning.planning.colored_noise import colored_noise
from drake_metaloco.learning.planning.icem import ICEMPlanner

ACTION_DIM = 12
COMMAND = 0.3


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


def _scored(planner: ICEMPlanner) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Records every batch of candidates `_plan` scores, with their returns, one entry
    per iteration (the planner's own roll-outs, unchanged)."""
    batches = []
    roll_out = planner._returns

    def spy(state, sequences, commanded_velocity, latent):
        returns = roll_out(state, sequences, commanded_velocity, latent)
        batches.append((sequences.clone(), returns.clone()))
        return returns

    planner._returns = spy
    return batches


def _contains_row(sequences: torch.Tensor, row: torch.Tensor) -> bool:
    return bool((sequences == row).flatten(1).all(dim=1).any())


def _optimum(horizon: int) -> float:
    """The return of holding every joint at COMMAND: velocity at the command every step."""
    return horizon * float(VELOCITY_ONLY(torch.tensor([COMMAND, 0.0, 0.0, 0.0, 0.0]), COMMAND))


def _toy_icem(sampler=None, **options) -> ICEMPlanner:
    options = {"population": 10, "iterations": 1, "horizon": 8, "seed": 0} | options
    return ICEMPlanner(
        _position_model, VELOCITY_ONLY, sampler or toy_sampler(ACTION_DIM), **options
    )


def _held(value: float, rows: int) -> torch.Tensor:
    return torch.full((rows, ACTION_DIM), value)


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
    scored = _scored(planner)
    action = planner.plan(torch.zeros(5), history, 0.3)
    warm = planner.warm_start
    assert warm.shape == (1 + planner.num_kept, 12, sampler.action_dim)
    # At the next step the history has moved by the chosen action; the kept elites are
    # shifted by one step and projected onto the new limits with the fresh samples.
    next_history = torch.cat((history[1:], action.unsqueeze(0)))
    first_step = len(scored)
    planner.plan(torch.zeros(5), next_history, 0.3)
    for index, (sequences, _) in enumerate(scored):
        violations = limit_violations(
            sampler, history if index < first_step else next_history, sequences
        )
        assert violations["box"] <= 0.0
        assert (
            max(violations[k] for k in ("velocity", "acceleration", "jerk")) <= POSITION_TOLERANCE
        )
    carried = scored[first_step][0][planner.populations[0] :][: planner.num_kept]
    assert len(carried) == planner.num_kept
    if planner.num_kept:  # the carried rows are the shifted elites, projected
        shifted = torch.cat((warm[1:, 1:], warm[1:, -1:]), dim=1)
        np.testing.assert_allclose(carried, sampler.project(shifted, next_history), atol=1e-6)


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
    # A warm-started step scores exactly that many rows.
    scored = _scored(planner)
    planner.plan(torch.zeros(5), torch.zeros(3, 12), 0.3)
    scored.clear()
    planner.plan(torch.zeros(5), torch.zeros(3, 12), 0.3)
    rows = sum(len(sequences) for sequences, _ in scored)
    assert rows * planner.horizon == planner.model_evaluations_per_step


def test_a_carried_elite_better_than_every_fresh_sample_is_the_plan():
    # The robot holds the optimum already; the carried mean (zeros) is poor, the carried
    # elite (the optimum) is the best candidate there is.
    planner = _toy_icem(keep_elite_fraction=0.5, initial_std=0.05)
    assert planner.num_kept == 1
    planner.warm_start = torch.stack((torch.zeros(8, ACTION_DIM), _held(COMMAND, 8)))
    scored = _scored(planner)
    action = planner.plan(torch.zeros(5), _held(COMMAND, 3), COMMAND)
    assert torch.equal(action, torch.full((ACTION_DIM,), COMMAND))
    assert planner.last_predicted_return == pytest.approx(_optimum(8))
    fresh = scored[0][1][: planner.populations[0]]
    assert float(fresh.max()) < _optimum(8) - 1e-3  # no fresh sample found it


def test_the_elites_kept_from_an_iteration_are_scored_again_at_the_next():
    for seed in range(4):
        planner = _toy_icem(
            population=20, iterations=3, elite_fraction=0.2, keep_elite_fraction=0.5, seed=seed
        )
        assert planner.num_kept == 2
        scored = _scored(planner)
        planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)
        assert len(scored) == 3
        best = []
        for (previous, previous_returns), (sequences, returns) in zip(
            scored, scored[1:], strict=False
        ):
            for row in torch.topk(previous_returns, planner.num_kept).indices:
                assert _contains_row(sequences, previous[row]), seed
            best.append((float(previous_returns.max()), float(returns.max())))
        # So an iteration never loses the best candidate of the last one.
        assert all(after >= before for before, after in best), (seed, best)


def test_the_mean_is_scored_at_the_last_iteration_and_is_the_plan_when_best():
    # The carried mean holds the optimum; the samples around it are wide and miss it.
    planner = _toy_icem(initial_std=0.5)
    planner.warm_start = _held(COMMAND, 8).unsqueeze(0)
    scored = _scored(planner)
    action = planner.plan(torch.zeros(5), _held(COMMAND, 3), COMMAND)
    sequences, returns = scored[-1]
    assert torch.equal(sequences[-1], _held(COMMAND, 8))  # the mean, last
    assert torch.equal(action, torch.full((ACTION_DIM,), COMMAND))
    assert planner.last_predicted_return == pytest.approx(_optimum(8))
    assert float(returns[:-1].max()) < _optimum(8) - 1e-3


def _free_sampler() -> ConstrainedActionSampler:
    """A wide box without smoothness limits: the candidates are the raw samples."""
    return ConstrainedActionSampler(
        np.full(ACTION_DIM, -10.0), np.full(ACTION_DIM, 10.0), constrained=False
    )


@pytest.mark.parametrize("momentum", [0.0, 0.7])
def test_momentum_keeps_that_share_of_the_old_mean(momentum):
    planner = _toy_icem(_free_sampler(), population=50, momentum=momentum)
    carried = torch.linspace(-1.0, 1.0, 8).unsqueeze(1).expand(8, ACTION_DIM)
    planner.warm_start = carried.unsqueeze(0)
    old_mean = torch.cat((carried[1:], carried[-1:]))  # shifted by one step
    scored = _scored(planner)
    planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)
    sequences, returns = scored[0]
    elite_mean = sequences[torch.topk(returns, planner.num_elites).indices].mean(dim=0)
    new_mean = planner.warm_start[0]
    expected = (1.0 - momentum) * elite_mean + momentum * old_mean
    np.testing.assert_allclose(new_mean, expected, atol=1e-5)
    assert float((elite_mean - old_mean).abs().max()) > 0.1  # the two differ


@pytest.mark.parametrize("momentum", [0.0, 0.9])
def test_momentum_keeps_that_share_of_the_old_std(momentum):
    # Velocity = joint 0 and a smooth reward: the elites are the sequences nearest the
    # command, far narrower than the 5 rad the samples start with.
    reward = WalkingReward(
        indices=TOY_INDICES,
        velocity_scale=5.0,
        height_weight=0.0,
        roll_weight=0.0,
        pitch_weight=0.0,
        yaw_weight=0.0,
    )
    sampler = ConstrainedActionSampler(
        np.full(ACTION_DIM, -100.0), np.full(ACTION_DIM, 100.0), constrained=False
    )
    planner = ICEMPlanner(
        velocity_is_first_action,
        reward,
        sampler,
        population=400,
        iterations=2,
        horizon=8,
        momentum=momentum,
        initial_std=5.0,
    )
    scored = _scored(planner)
    planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)
    (first, first_returns), (second, _) = scored
    elite_std = first[torch.topk(first_returns, planner.num_elites).indices].std(
        dim=0, correction=0
    )[:, 0]
    expected = float(((1.0 - momentum) * elite_std + momentum * 5.0).mean())
    spread = float(second[: planner.populations[1], :, 0].std(dim=0).mean())
    assert spread == pytest.approx(expected, rel=0.1)
    assert float(elite_std.mean()) < 0.6 * 5.0  # so the share kept matters


def _roughness(noise_exponent: float) -> float:
    """Mean squared step-to-step change of the first iteration's samples, per variance:
    2 for white noise, near 0 for smooth (brown) sequences."""
    planner = _toy_icem(
        _free_sampler(), population=400, horizon=32, noise_exponent=noise_exponent, initial_std=1.0
    )
    scored = _scored(planner)
    planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)
    sequences = scored[0][0][: planner.populations[0]]
    return float(sequences.diff(dim=1).pow(2).mean() / sequences.var(dim=1).mean())


def test_a_higher_noise_exponent_draws_smoother_candidates():
    white, pink, brown = (_roughness(beta) for beta in (0.0, 1.0, 2.5))
    assert white == pytest.approx(2.0, rel=0.1)
    assert white > 2 * pink > 0 and pink > 2 * brown > 0


def test_the_plan_is_the_first_action_of_the_best_candidate_scored():
    planner = _toy_icem(population=30, iterations=3, keep_elite_fraction=0.3, seed=3)
    scored = _scored(planner)
    action = planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)
    sequences = torch.cat([batch for batch, _ in scored])
    returns = torch.cat([batch_returns for _, batch_returns in scored])
    best = int(torch.argmax(returns))
    assert planner.last_predicted_return == pytest.approx(float(returns[best]))
    assert torch.equal(action, sequences[best, 0])


def test_with_return_mean_elites_the_plan_is_the_refitted_means_first_action():
    history = torch.zeros(3, ACTION_DIM)
    planner = _toy_icem(population=30, iterations=2, return_mean_elites=True)
    action = planner.plan(torch.zeros(5), history, COMMAND)
    mean = planner.warm_start[0]
    low, high = planner.sampler.feasible_interval(history)
    assert torch.equal(action, torch.clamp(mean[0], low, high))
    best_first = _toy_icem(population=30, iterations=2).plan(torch.zeros(5), history, COMMAND)
    assert not torch.equal(action, best_first)


def test_the_condition_latent_reaches_the_model():
    seen = []

    def model(state, action, latent=None):
        seen.append(latent)
        next_state = state.clone()
        next_state[..., 0] = action.mean(dim=-1) + latent[0]
        return next_state

    latent = torch.tensor([0.2, -1.0])
    planner = ICEMPlanner(model, VELOCITY_ONLY, toy_sampler(ACTION_DIM), population=10, horizon=4)
    planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND, latent=latent)
    assert seen and all(torch.equal(given, latent) for given in seen)


def test_a_seed_gives_one_plan_and_another_seed_another():
    def plans(seed: int) -> torch.Tensor:
        planner = _toy_icem(population=20, iterations=2, seed=seed)
        return torch.stack(
            [planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND) for _ in range(3)]
        )

    torch.manual_seed(123)  # the global generator must not matter
    first = plans(0)
    torch.manual_seed(456)
    assert torch.equal(plans(0), first)
    assert not torch.equal(plans(1), first)


def test_without_a_warm_start_the_mean_holds_the_last_action():
    history = torch.stack([torch.full((ACTION_DIM,), value) for value in (0.1, 0.15, 0.2)])
    planner = _toy_icem(initial_std=0.3)
    scored = _scored(planner)
    planner.plan(torch.zeros(5), history, COMMAND)
    mean_candidate = scored[-1][0][-1]  # the mean, scored last, projected
    expected = planner.sampler.project(history[-1].expand(1, 8, ACTION_DIM), history)[0]
    assert torch.equal(mean_candidate, expected)
    assert float((mean_candidate[0] - history[-1]).abs().max()) < 0.06  # near the last one


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"population": 1}, "^need population >= 2, iterations >= 1 and population_decay >= 1$"),
        ({"iterations": 0}, "^need population >= 2"),
        ({"population_decay": 0.99}, "^need population >= 2"),
        ({"elite_fraction": 0.0}, r"^elite_fraction must be in \(0, 1\], keep_elite_fraction in"),
        ({"elite_fraction": 1.01}, "^elite_fraction must be in"),
        ({"keep_elite_fraction": -0.01}, "^elite_fraction must be in"),
        ({"keep_elite_fraction": 1.01}, "^elite_fraction must be in"),
        ({"momentum": 1.0}, "^need 0 <= momentum < 1 and noise_exponent >= 0$"),
        ({"momentum": -0.01}, "^need 0 <= momentum"),
        ({"noise_exponent": -0.01}, "^need 0 <= momentum"),
    ],
)
def test_options_out_of_range_are_refused_by_name(options, message):
    with pytest.raises(ValueError, match=message):
        _toy_icem(**options)


def test_the_edges_of_the_option_ranges_are_taken():
    for options in (
        {"population": 2, "population_decay": 1.0},
        {"iterations": 1, "elite_fraction": 1.0, "keep_elite_fraction": 1.0},
        {"keep_elite_fraction": 0.0, "momentum": 0.0, "noise_exponent": 0.0},
    ):
        planner = _toy_icem(**options)
        planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)
    assert _toy_icem(population=2).populations == [4]  # at least twice the 2 elites
    assert _toy_icem(population=10, iterations=3, population_decay=2.0).populations == [10, 5, 4]


def test_a_warm_start_of_the_wrong_shape_is_refused():
    planner = _toy_icem()
    for shape in ((8, ACTION_DIM), (2, 7, ACTION_DIM), (2, 8, ACTION_DIM + 1)):
        planner.warm_start = torch.zeros(shape)
        with pytest.raises(ValueError, match=r"warm_start must have shape \(1 \+ kept elites, 8"):
            planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)


def test_the_std_never_drops_below_its_floor():
    # Everything scores alike where the velocity is far off: the elites are any ten
    # samples, their std about the initial 0.5; a floor of 2 rad widens the next ones.
    planner = _toy_icem(
        _free_sampler(), population=400, iterations=2, momentum=0.0, initial_std=0.5
    )
    planner.std_floor = 2.0
    scored = _scored(planner)
    planner.plan(torch.zeros(5), torch.zeros(3, ACTION_DIM), COMMAND)
    second = scored[1][0][: planner.populations[1]]
    assert float(second.std(dim=0).mean()) == pytest.approx(2.0, rel=0.1)


def test_the_defaults_the_shipped_experts_plan_with_are_the_icem_papers():
    # The shipped experts set only population, iterations and horizon: every other
    # option is a default, and changing one changes every shipped plan. Pinneri et al.
    # (2020): coloured noise of exponent 2, 10 % elites, 30 % of them kept, population
    # decay 1.25, momentum 0.1; the std floor is CEM's here (0.05 rad).
    planner = _toy_icem(population=100, iterations=3)
    assert planner.noise_exponent == 2.0 and planner.momentum == 0.1
    assert (planner.num_elites, planner.num_kept) == (10, 3)
    assert planner.populations == [100, 80, 64]
    assert planner.std_floor == 0.05 and not planner.return_mean_elites
    assert ICEMPlanner(_position_model, VELOCITY_ONLY, toy_sampler(12)).populations == [100, 80, 64]


def test_colored_noise_of_one_step_is_white_and_bad_shapes_are_refused():
    single = colored_noise(2.0, (20000, 1), generator=torch.Generator().manual_seed(0))
    assert single.shape == (20000, 1)
    assert float(single.var()) == pytest.approx(1.0, abs=0.05)
    with pytest.raises(ValueError, match=r"^the last axis must have at least one entry$"):
        colored_noise(2.0, (3, 0))
    with pytest.raises(ValueError, match=r"^beta must be non-negative, got -1.0$"):
        colored_noise(-1.0, (3, 4))


@pytest.mark.parametrize("length", [9, 10, 15])
@pytest.mark.parametrize("beta", [0.0, 2.0])
def test_colored_noise_has_unit_variance_at_every_step_of_short_odd_and_even_sequences(
    beta, length
):
    # The horizons iCEM plans over: the mean (and, for an even length, the Nyquist) term is
    # real, and the normalisation counts each term once or twice accordingly.
    noise = colored_noise(beta, (40000, length), generator=torch.Generator().manual_seed(1))
    per_step = noise.var(dim=0)
    assert torch.allclose(per_step, torch.ones(length), atol=0.04), per_step
