"""The push block: scheduled forces on the base."""

import numpy as np
import pytest
from pydrake.multibody.tree import BodyIndex

from drake_metaloco.blocks.perturbations.push import BaseForceSchedule, PushConfig
from drake_metaloco.blocks.schedule import ConfigError


def test_push_schedule_adds_overlapping_forces_in_time():
    pushes = BaseForceSchedule(
        BodyIndex(1),
        [PushConfig(1.0, 0.2, [0.0, 10.0, 0.0]), PushConfig(1.1, 1.0, [1.0, 0.0, 0.0])],
    )
    context = pushes.CreateDefaultContext()
    for time, expected in [
        (0.5, [0, 0, 0]),
        (1.05, [0, 10, 0]),
        (1.15, [1, 10, 0]),
        (1.5, [1, 0, 0]),
        (2.2, [0, 0, 0]),
    ]:
        context.SetTime(time)
        (applied,) = pushes.get_output_port().Eval(context)
        assert applied.body_index == BodyIndex(1)
        assert applied.F_Bq_W.translational() == pytest.approx(expected)


def _drawn(pushes: BaseForceSchedule, seed: int) -> list[tuple[float, list[float]]]:
    context = pushes.CreateDefaultContext()
    pushes.SetSeed(context, seed)
    return [(start, list(force)) for start, _, force in pushes.pushes(context)]


def test_a_random_push_is_reproducible_by_seed_and_drawn_in_its_ranges():
    config = PushConfig(
        duration_s=0.2,
        force_N=[0.0, 12.0, 0.0],
        random_start_s=[2.0, 8.0],
        random_yaw_deg=[-180.0, 180.0],
        random_scale=[0.5, 1.5],
    )
    pushes = BaseForceSchedule(BodyIndex(1), [config])
    assert _drawn(pushes, 7) == _drawn(pushes, 7)
    draws = [_drawn(pushes, seed)[0] for seed in range(40)]
    starts = [start for start, _ in draws]
    magnitudes = [np.linalg.norm(force) for _, force in draws]
    assert min(starts) >= 2.0 and max(starts) <= 8.0 and len(set(starts)) > 20
    assert all(6.0 - 1e-9 <= m <= 18.0 + 1e-9 for m in magnitudes)
    # Directions all around: pushes from behind, the front and both sides.
    angles = [np.arctan2(force[1], force[0]) for _, force in draws]
    assert np.ptp(angles) > 1.5 * np.pi
    # The force is applied at the drawn time, not at start_s.
    context = pushes.CreateDefaultContext()
    pushes.SetSeed(context, 3)
    ((start, force),) = _drawn(pushes, 3)
    context.SetTime(start + 0.1)
    (applied,) = pushes.get_output_port().Eval(context)
    assert applied.F_Bq_W.translational() == pytest.approx(force)
    context.SetTime(start - 0.05)
    (applied,) = pushes.get_output_port().Eval(context)
    assert applied.F_Bq_W.translational() == pytest.approx([0, 0, 0])


def test_a_fixed_push_ignores_the_seed():
    pushes = BaseForceSchedule(BodyIndex(1), [PushConfig(1.0, 0.2, [0.0, 10.0, 0.0])])
    assert _drawn(pushes, 1) == _drawn(pushes, 2) == [(1.0, [0.0, 10.0, 0.0])]


@pytest.mark.parametrize(
    "field, value",
    [("random_start_s", [3.0]), ("random_yaw_deg", [10.0, -10.0]), ("random_scale", [0.5, 200.0])],
)
def test_a_bad_random_push_range_is_refused_by_name(field, value):
    with pytest.raises(ConfigError, match=field):
        PushConfig(**{field: value}).validate()
