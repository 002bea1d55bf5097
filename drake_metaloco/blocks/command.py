"""The commanded forward velocity: constant, piecewise linear, or re-drawn at random."""

# No `from __future__ import annotations`: yaml_load_typed needs the config's real types.
import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem

from drake_metaloco.blocks.schedule import (
    MAX_TIME_S,
    ConfigError,
    check_number,
    check_schedule,
    piecewise_linear,
)

_MAX_RANDOM_SEGMENTS = 512
#: The fastest forward or backward command a scenario may give (m/s).
MAX_COMMAND_MPS = 2.0


@dataclasses.dataclass
class VelocityCommandConfig:
    """The commanded forward velocity: piecewise linear, or random when the interval > 0."""

    times_s: list[float] = dataclasses.field(default_factory=lambda: [0.0])
    values: list[float] = dataclasses.field(default_factory=lambda: [0.5])
    random_interval_s: float = 0.0
    random_low: float = -0.2
    random_high: float = 0.5

    def validate(self) -> None:
        """Raises ConfigError naming the first impossible value and its valid range."""
        check_schedule(self.times_s, self.values, "command")
        for value in (*self.values, self.random_low, self.random_high):
            check_number(value, "command velocity", -MAX_COMMAND_MPS, MAX_COMMAND_MPS)
        check_number(self.random_interval_s, "command random_interval_s", 0.0, MAX_TIME_S)
        if self.random_low > self.random_high:
            raise ConfigError("command: need random_interval_s >= 0 and random_low <= random_high")


class VelocityCommandSource(LeafSystem):
    """Outputs the commanded forward velocity (m/s) at the current time.

    Either piecewise linear through (`times_s`, `values`), or, when `random_interval_s`
    is set, a new value drawn uniformly in [`random_low`, `random_high`] every
    `random_interval_s` seconds; the draws are a parameter of the context, set by
    `SetSeed`, so that episodes differ by seed and one seed gives one command.

    .. pydrake_system::

        name: VelocityCommandSource
        output_ports:
        - commanded_forward_velocity
    """

    def __init__(
        self,
        times_s: Sequence[float] = (0.0,),
        values: Sequence[float] = (0.5,),
        *,
        random_interval_s: float = 0.0,
        random_low: float = -0.2,
        random_high: float = 0.5,
    ) -> None:
        super().__init__()
        VelocityCommandConfig(
            list(times_s), list(values), random_interval_s, random_low, random_high
        ).validate()
        self._times_s = tuple(times_s)
        self._values = tuple(values)
        self._random_interval_s = random_interval_s
        self._random_range = (random_low, random_high)
        self._draws_index = self.DeclareNumericParameter(
            BasicVector(np.full(_MAX_RANDOM_SEGMENTS, values[0], dtype=float))
        )
        self.DeclareVectorOutputPort(
            "commanded_forward_velocity", 1, self.CalcCommandedForwardVelocity
        )

    @property
    def is_random(self) -> bool:
        return self._random_interval_s > 0

    def SetSeed(self, context: Context, seed: int) -> None:
        if not self.is_random:
            return
        draws = np.random.default_rng([seed, 0xC0DE]).uniform(
            *self._random_range, size=_MAX_RANDOM_SEGMENTS
        )
        context.get_mutable_numeric_parameter(self._draws_index).SetFromVector(draws)

    def command_at(self, context: Context, time: float) -> float:
        if self.is_random:
            segment = min(int(time // self._random_interval_s), _MAX_RANDOM_SEGMENTS - 1)
            return float(context.get_numeric_parameter(self._draws_index).GetAtIndex(segment))
        return piecewise_linear(self._times_s, self._values, time)

    def CalcCommandedForwardVelocity(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self.command_at(context, context.get_time()))


def AddVelocityCommand(
    builder: DiagramBuilder, config: VelocityCommandConfig
) -> VelocityCommandSource:
    """Adds the command of `config` as the system "velocity_command"."""
    return builder.AddNamedSystem(
        "velocity_command",
        VelocityCommandSource(
            config.times_s,
            config.values,
            random_interval_s=config.random_interval_s,
            random_low=config.random_low,
            random_high=config.random_high,
        ),
    )
