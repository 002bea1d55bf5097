"""Schedules over time."""

import pytest

from drake_metaloco.blocks.schedule import piecewise_linear


def test_piecewise_linear_schedule_with_a_step():
    times, values = [0.0, 10.0, 10.0, 15.0], [0.8, 0.1, 0.5, 0.5]
    assert piecewise_linear(times, values, -1.0) == 0.8
    assert piecewise_linear(times, values, 5.0) == pytest.approx(0.45)
    assert piecewise_linear(times, values, 10.0) == 0.5
    assert piecewise_linear(times, values, 99.0) == 0.5
