"""The velocity command block."""

import pytest

from drake_metaloco.blocks.command import VelocityCommandSource


def test_velocity_command_random_draws_depend_on_the_seed_only():
    command = VelocityCommandSource(random_interval_s=2.0, random_low=-0.2, random_high=0.5)
    context = command.CreateDefaultContext()
    command.SetSeed(context, 3)
    first = [command.command_at(context, t) for t in (0.0, 1.9, 2.0, 4.5)]
    assert first[0] == first[1] != first[2]
    assert all(-0.2 <= value <= 0.5 for value in first)
    command.SetSeed(context, 3)
    assert [command.command_at(context, t) for t in (0.0, 1.9, 2.0, 4.5)] == first
    command.SetSeed(context, 4)
    assert command.command_at(context, 0.0) != first[0]


def test_velocity_command_ramp():
    command = VelocityCommandSource([0.0, 10.0], [0.5, -0.2])
    context = command.CreateDefaultContext()
    context.SetTime(5.0)
    assert command.get_output_port().Eval(context)[0] == pytest.approx(0.15)
