"""The push block: scheduled forces on the base."""

import pytest
from pydrake.multibody.tree import BodyIndex

from drake_metaloco.blocks.perturbations.push import BaseForceSchedule, PushConfig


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
