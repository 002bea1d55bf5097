"""The action sampler: every sampled or projected step obeys the box and smoothness limits."""

import numpy as np
import pytest
import torch
from hypothesis import assume, given
from hypothesis import strategies as st

from drake_metaloco.learning import ConstrainedActionSampler

# Per-leg (shoulder, leg, foot) box of the authors' code, four legs.
LOWER = np.tile([-0.1, 0.4, -1.2], 4)
UPPER = np.tile([0.1, 0.8, -0.8], 4)
# Float32 rounding of positions around 1 rad is ~1e-7; the checks allow a few of those.
POSITION_TOLERANCE = 2e-6


def limit_violations(sampler: ConstrainedActionSampler, history, sequences) -> dict[str, float]:
    """How far (rad, as per-step displacements) each limit is exceeded; <= 0 means obeyed."""
    full = torch.cat((history.expand(sequences.shape[0], 3, -1), sequences), dim=1).double()
    lower, upper = sampler.lower.double(), sampler.upper.double()
    dt = sampler.dt
    first = full.diff(dim=1)[:, 2:]  # displacements of the new steps
    second = full.diff(n=2, dim=1)[:, 1:]
    third = full.diff(n=3, dim=1)
    return {
        "box": float(torch.maximum(lower - sequences, sequences - upper).max()),
        "velocity": float((first.abs() - sampler.max_velocity.double() * dt).max()),
        "acceleration": float((second.abs() - sampler.max_acceleration.double() * dt**2).max()),
        "jerk": float((third.abs() - sampler.max_jerk.double() * dt**3).max()),
    }


def can_stop_inside(position, displacement, lower, upper, acceleration_step) -> bool:
    """Brute force: braking as hard as allowed from (position, displacement) stays in the box."""
    for start, moving, wall, sign in (
        (position, displacement, upper, 1.0),
        (position, displacement, lower, -1.0),
    ):
        step = sign * moving
        reached = sign * start
        while step > 0:
            step -= acceleration_step
            if step > 0:
                reached += step
        if reached > sign * wall + 1e-6:
            return False
    return True


@st.composite
def viable_problems(draw):
    """A sampler with random box and limits (jerk not binding) and a viable history."""
    action_dim = draw(st.integers(1, 4))
    dt = draw(st.sampled_from([0.005, 0.01, 0.02, 0.05]))
    lower = np.array([draw(st.floats(-2.5, 1.0)) for _ in range(action_dim)])
    width = np.array([draw(st.floats(0.0, 1.5)) for _ in range(action_dim)])
    upper = lower + width
    max_velocity = draw(st.floats(0.5, 20.0))
    max_acceleration = draw(st.floats(5.0, 200.0))
    # max_jerk * dt >= 2 * max_acceleration: the guarantee's condition (the paper's is = 2).
    max_jerk = draw(st.floats(1.0, 4.0)) * 2.0 * max_acceleration / dt
    sampler = ConstrainedActionSampler(
        lower,
        upper,
        dt=dt,
        max_velocity=max_velocity,
        max_acceleration=max_acceleration,
        max_jerk=max_jerk,
    )
    velocity_step = max_velocity * dt
    acceleration_step = max_acceleration * dt**2
    history = np.zeros((3, action_dim))
    for joint in range(action_dim):
        position = lower[joint] + draw(st.floats(0.0, 1.0)) * width[joint]
        displacement = draw(st.floats(-1.0, 1.0)) * velocity_step
        change = draw(st.floats(-1.0, 1.0)) * acceleration_step
        previous_displacement = displacement - change
        history[:, joint] = [
            position - displacement - previous_displacement,
            position - displacement,
            position,
        ]
        assume(abs(previous_displacement) <= velocity_step)
        assume(np.all(history[:, joint] >= lower[joint]))
        assume(np.all(history[:, joint] <= upper[joint]))
        assume(
            can_stop_inside(position, displacement, lower[joint], upper[joint], acceleration_step)
        )
    history = torch.tensor(history, dtype=torch.float32)
    # The float32 history must itself be inside the box.
    assume(bool(((history >= sampler.lower) & (history <= sampler.upper)).all()))
    seed = draw(st.integers(0, 2**31 - 1))
    return sampler, history, seed


@given(viable_problems())
def test_sampled_sequences_obey_every_limit(problem):
    sampler, history, seed = problem
    generator = torch.Generator().manual_seed(seed)
    sequences = sampler.sample(history, 64, 30, generator)
    assert sequences.shape == (64, 30, sampler.action_dim)
    assert sequences.dtype == torch.float32
    violations = limit_violations(sampler, history, sequences)
    assert violations["box"] <= 0.0, violations
    for name in ("velocity", "acceleration", "jerk"):
        assert violations[name] <= POSITION_TOLERANCE, violations


@given(viable_problems(), st.floats(0.01, 3.0))
def test_projected_sequences_obey_every_limit(problem, spread):
    sampler, history, seed = problem
    generator = torch.Generator().manual_seed(seed)
    raw = history[-1] + spread * torch.randn((64, 30, sampler.action_dim), generator=generator)
    projected = sampler.project(raw, history)
    violations = limit_violations(sampler, history, projected)
    assert violations["box"] <= 0.0, violations
    for name in ("velocity", "acceleration", "jerk"):
        assert violations[name] <= POSITION_TOLERANCE, violations


@given(viable_problems())
def test_projecting_a_feasible_sequence_leaves_it_unchanged(problem):
    sampler, history, seed = problem
    sequences = sampler.sample(history, 16, 10, torch.Generator().manual_seed(seed))
    torch.testing.assert_close(sampler.project(sequences, history), sequences, atol=1e-6, rtol=0)


def test_paper_limits_hold_over_a_long_horizon_from_standing():
    sampler = ConstrainedActionSampler(LOWER, UPPER)
    history = sampler.hold_history((LOWER + UPPER) / 2)
    sequences = sampler.sample(history, 200, 250, torch.Generator().manual_seed(0))
    violations = limit_violations(sampler, history, sequences)
    assert violations["box"] <= 0.0
    assert max(violations[name] for name in ("velocity", "acceleration", "jerk")) <= 1e-6
    # The limits are not so tight that nothing moves: the box gets explored.
    assert float(sequences.amax(dim=(0, 1))[0]) > 0.09
    assert float(sequences.amin(dim=(0, 1))[0]) < -0.09
    assert not sampler.jerk_can_bind


def test_feasible_interval_matches_the_limits_by_hand():
    sampler = ConstrainedActionSampler([-1.0], [1.0], dt=0.02)
    # At rest in the middle: only the acceleration limit binds (80 * 0.02^2 = 0.032 rad).
    low, high = sampler.feasible_interval(torch.zeros(3, 1))
    assert float(low) == pytest.approx(-0.032)
    assert float(high) == pytest.approx(0.032)
    # Moving at 0.15 rad per step: the velocity limit (0.16 rad per step) caps the top,
    # the acceleration limit the bottom.
    history = torch.tensor([[0.0], [0.15], [0.3]])
    low, high = sampler.feasible_interval(history)
    assert float(low) == pytest.approx(0.3 + 0.15 - 0.032)
    assert float(high) == pytest.approx(0.3 + 0.16)
    # Batched histories give batched bounds.
    low, high = sampler.feasible_interval(torch.stack((torch.zeros(3, 1), history)))
    assert low.shape == high.shape == (2, 1)


def test_braking_bound_stops_before_the_wall():
    sampler = ConstrainedActionSampler([-1.0], [1.0], dt=0.02)
    acceleration_step = 80.0 * 0.02**2
    # At 0.85 rad moving up by 0.1 rad per step the acceleration limit would allow 0.982,
    # but from there the robot could not stop before 1.0; the braking bound gives 0.932.
    history = torch.tensor([[0.65], [0.75], [0.85]])
    _, high = sampler.feasible_interval(history)
    top = float(high)
    assert top == pytest.approx(0.85 + (0.15 + 0.016 * 6) / 3, abs=1e-6)
    assert can_stop_inside(top, top - 0.85, -1.0, 1.0, acceleration_step)
    assert not can_stop_inside(top + 1e-4, top + 1e-4 - 0.85, -1.0, 1.0, acceleration_step)


def test_an_infeasible_history_still_gives_actions_in_the_box():
    sampler = ConstrainedActionSampler(LOWER, UPPER)
    # Far outside the box and moving fast: no limit can be met, the box wins.
    history = torch.tensor(np.stack([UPPER + 0.5, UPPER + 1.0, UPPER + 2.0]), dtype=torch.float32)
    low, high = sampler.feasible_interval(history)
    assert bool((low <= high).all())
    assert bool((low >= sampler.lower).all()) and bool((high <= sampler.upper).all())
    for sequences in (
        sampler.sample(history, 32, 10, torch.Generator().manual_seed(1)),
        sampler.project(torch.randn(32, 10, 12), history),
    ):
        assert bool((sequences >= sampler.lower).all())
        assert bool((sequences <= sampler.upper).all())


def test_unconstrained_mode_stays_in_the_box_but_ignores_the_smoothness_limits():
    sampler = ConstrainedActionSampler(LOWER, UPPER, constrained=False)
    history = sampler.hold_history((LOWER + UPPER) / 2)
    sequences = sampler.sample(history, 100, 20, torch.Generator().manual_seed(0))
    violations = limit_violations(sampler, history, sequences)
    assert violations["box"] <= 0.0
    assert violations["velocity"] > 0.0
    projected = sampler.project(torch.randn(10, 5, 12) * 3.0, history)
    assert bool((projected >= sampler.lower).all()) and bool((projected <= sampler.upper).all())


def test_per_sequence_histories_and_shape_errors():
    sampler = ConstrainedActionSampler(LOWER, UPPER)
    histories = sampler.hold_history((LOWER + UPPER) / 2).expand(5, 3, 12)
    sequences = sampler.sample(histories, 5, 4)
    assert sequences.shape == (5, 4, 12)
    with pytest.raises(ValueError, match="history"):
        sampler.sample(torch.zeros(2, 12), 5, 4)
    with pytest.raises(ValueError, match="does not match"):
        sampler.sample(histories, 6, 4)
    with pytest.raises(ValueError, match="lower"):
        ConstrainedActionSampler(UPPER, LOWER)
    with pytest.raises(ValueError, match="max_velocity"):
        ConstrainedActionSampler(LOWER, UPPER, max_velocity=0.0)


def test_same_generator_seed_gives_the_same_sequences():
    sampler = ConstrainedActionSampler(LOWER, UPPER)
    history = sampler.hold_history((LOWER + UPPER) / 2)
    first = sampler.sample(history, 8, 5, torch.Generator().manual_seed(3))
    again = sampler.sample(history, 8, 5, torch.Generator().manual_seed(3))
    assert torch.equal(first, again)


def test_a_binding_jerk_limit_is_reported_and_the_box_still_holds():
    sampler = ConstrainedActionSampler(LOWER, UPPER, max_jerk=500.0)
    assert sampler.jerk_can_bind
    history = sampler.hold_history((LOWER + UPPER) / 2)
    sequences = sampler.sample(history, 50, 100, torch.Generator().manual_seed(2))
    violations = limit_violations(sampler, history, sequences)
    assert violations["box"] <= 0.0
    assert violations["velocity"] <= POSITION_TOLERANCE


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"upper": [0.5, 0.5]}, "upper must have shape (3,), got (2,)"),
        ({"lower": [[0.0, 0.0, 0.0]]}, "lower must have shape (action_dim,), got (1, 3)"),
        ({"max_velocity": [1.0, 1.0]}, "max_velocity must have shape (3,), got (2,)"),
        ({"max_acceleration": [1.0]}, "max_acceleration must have shape (3,), got (1,)"),
        ({"max_jerk": [1.0] * 4}, "max_jerk must have shape (3,), got (4,)"),
        ({"max_velocity": [1.0, float("nan"), 1.0]}, "max_velocity must be finite"),
        ({"dt": 0.0}, "dt must be positive, got 0.0"),
        ({"lower": [0.0, 0.6, 0.0]}, "lower must be <= upper in every dimension"),
    ],
)
def test_the_sampler_refuses_bad_limits_by_name(options, message):
    arguments = {"lower": [-0.5] * 3, "upper": [0.5] * 3} | options
    lower, upper = arguments.pop("lower"), arguments.pop("upper")
    with pytest.raises(ValueError) as refused:
        ConstrainedActionSampler(np.asarray(lower), np.asarray(upper), **arguments)
    assert str(refused.value) == message


def test_a_binding_jerk_limit_holds_for_almost_every_sampled_step():
    dt, jerk = 0.02, 2000.0  # jerk * dt = 40 < 2 * 80: the jerk limit binds
    # A box far wider than 12 steps can cross: no wall forces a jerk beyond the limit.
    sampler = ConstrainedActionSampler(np.full(3, -5.0), np.full(3, 5.0), max_jerk=jerk)
    assert sampler.jerk_can_bind
    history = torch.zeros(3, 3)
    sequences = sampler.sample(history, 200, 12, torch.Generator().manual_seed(0))
    path = torch.cat((history.expand(200, -1, -1), sequences), dim=1)
    third = (torch.diff(path, n=3, dim=1) / dt**3).abs()
    # Feasibility wins where braking needs more (`jerk_can_bind`): a few steps in a
    # hundred; without the limit more than half of them would exceed it.
    assert float((third > 1.01 * jerk).float().mean()) < 0.03
    assert float(third.max()) > 0.5 * jerk  # the limit is reached, not just obeyed
