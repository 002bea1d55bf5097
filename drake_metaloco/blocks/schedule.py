"""Values scheduled over time, and the range checks of the numbers that configure blocks."""

import math
from collections.abc import Sequence

import numpy as np

#: The latest time a schedule may name (an hour: longer is not an episode of this robot).
MAX_TIME_S = 3600.0
#: The most knots a schedule may have (a value every 0.36 s of the longest episode).
MAX_KNOTS = 10_000


class ConfigError(ValueError):
    """A block configuration that cannot be simulated; the message names the field."""


def check_number(
    value: float, name: str, low: float, high: float, *, infinite_high: bool = False
) -> None:
    """Raises ConfigError unless low <= value <= high (value may be +inf if allowed)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    if math.isinf(value) and value > 0 and infinite_high:
        return
    if not math.isfinite(value) or not low <= value <= high:
        upper = "inf" if infinite_high else f"{high:g}"
        raise ConfigError(f"{name} must be finite and in [{low:g}, {upper}], got {value}")


def check_schedule(times_s: Sequence[float], values: Sequence[float], what: str) -> None:
    """Raises ConfigError unless the knots are as many as the values, in time order."""
    if len(times_s) == 0 or len(times_s) != len(values):
        raise ConfigError(f"{what}: times_s and values must be non-empty and equally long")
    if len(times_s) > MAX_KNOTS:
        raise ConfigError(f"{what}: {len(times_s)} times_s and values; at most {MAX_KNOTS}")
    for time_s in times_s:
        check_number(time_s, f"{what} times_s", 0.0, MAX_TIME_S)
    if any(later < earlier for earlier, later in zip(times_s, times_s[1:], strict=False)):
        raise ConfigError(f"{what}: times_s must be non-decreasing, got {list(times_s)}")


def piecewise_linear(times_s: Sequence[float], values: Sequence[float], time: float) -> float:
    """Linear between knots, constant outside; a repeated time is a step (right value wins)."""
    times = np.asarray(times_s, float)
    knot = int(np.searchsorted(times, time, side="right"))
    if knot == 0:
        return float(values[0])
    if knot == len(times):
        return float(values[-1])
    t0, t1 = times[knot - 1], times[knot]
    v0, v1 = values[knot - 1], values[knot]
    return float(v0 + (v1 - v0) * (time - t0) / (t1 - t0))
