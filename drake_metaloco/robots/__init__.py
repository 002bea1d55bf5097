"""The robots: one module per robot, each defining `DESCRIPTION` (a `RobotDescription`).

A module here is a robot: `robot_description("NAME")` imports `drake_metaloco.robots.NAME`
and returns its description, so adding a robot is adding its module (and its model),
nothing else (docs/robot.md). SpotMicro is the default everywhere.
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache

from drake_metaloco.robots.description import (
    LegDescription,
    RobotDescription,
    RobotDescriptionError,
    mirrored_name,
)

__all__ = [
    "DEFAULT_ROBOT",
    "LegDescription",
    "RobotDescription",
    "RobotDescriptionError",
    "mirrored_name",
    "robot_description",
    "robot_names",
]

DEFAULT_ROBOT = "spotmicro"
_NOT_ROBOTS = ("description",)


def robot_names() -> tuple[str, ...]:
    """The robots there are descriptions of, the default first."""
    names = sorted(
        module.name
        for module in pkgutil.iter_modules(__path__)
        if not module.name.startswith("_") and module.name not in _NOT_ROBOTS
    )
    return (DEFAULT_ROBOT, *(name for name in names if name != DEFAULT_ROBOT))


@cache
def robot_description(name: str = DEFAULT_ROBOT) -> RobotDescription:
    """The description of robot `name`; a ValueError naming the valid robots for an
    unknown one."""
    if name not in robot_names():
        raise ValueError(f"unknown robot {name!r}; valid robots: {', '.join(robot_names())}")
    description = importlib.import_module(f"{__name__}.{name}").DESCRIPTION
    if not isinstance(description, RobotDescription) or description.name != name:
        raise RobotDescriptionError(
            f"{__name__}.{name}.DESCRIPTION must be the RobotDescription named {name!r}"
        )
    return description
