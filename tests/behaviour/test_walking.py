"""The shipped default expert walks where it is told, less far on slippery ground."""

import pytest

EXPERT = "expert:default"
DURATION_S = 2.0
#: The share of the commanded speed the expert must make good over 2 s from standing.
#: It makes about 0.8 of it forward and 0.75 backward (seeds 0 and 1); without the
#: planner's warm start about 0.5 forward and 0.3-0.6 backward.
FAIR_SHARE = 0.6


def backward(speed_mps: float) -> str:
    return f"command: {{times_s: [0.0], values: [{-speed_mps}]}}"


@pytest.mark.parametrize("seed", [0, 1])
def test_the_default_expert_walks_forward_at_a_fair_share_of_its_command(episode, seed):
    log, metrics = episode("default", EXPERT, duration_s=DURATION_S, seed=seed)
    assert not log.fell
    assert log.commands == pytest.approx(0.5)  # the default scenario's command
    assert metrics["mean_forward_velocity_mps"] >= FAIR_SHARE * 0.5, metrics


@pytest.mark.parametrize("seed", [0, 1])
def test_the_default_expert_walks_backward_when_told(episode, seed):
    log, metrics = episode("default", EXPERT, backward(0.2), duration_s=DURATION_S, seed=seed)
    assert not log.fell
    assert log.commands == pytest.approx(-0.2)
    assert metrics["mean_forward_velocity_mps"] <= -FAIR_SHARE * 0.2, metrics


def test_on_slippery_ground_the_expert_walks_less_far_than_on_dry(episode):
    # μ 0.2 against 0.8, same seed and command: the feet slip, each step carries it less
    # (about 0.3 m against 0.8 m in 2 s).
    _, dry = episode("default", EXPERT, duration_s=DURATION_S)
    _, slippery = episode("slippery", EXPERT, duration_s=DURATION_S)
    assert not dry["fell"] and not slippery["fell"]
    assert 0.0 < slippery["distance_m"] < 0.7 * dry["distance_m"], (slippery, dry)
