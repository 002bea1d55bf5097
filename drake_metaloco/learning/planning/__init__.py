"""Sampling-based MPC: action sampling, the reward, roll-outs and the planners by name."""

from typing import Any

from drake_metaloco.learning.planning.icem import ICEMPlanner
from drake_metaloco.learning.planning.options import PLANNERS, planner_class
from drake_metaloco.learning.planning.planners import (
    CrossEntropyPlanner,
    MPPIPlanner,
    Planner,
    RandomShootingPlanner,
)

__all__ = [
    "PLANNERS",
    "CrossEntropyPlanner",
    "ICEMPlanner",
    "MPPIPlanner",
    "Planner",
    "RandomShootingPlanner",
    "make_planner",
]


def make_planner(name: str, **kwargs: Any) -> Planner:
    """Build the planner called ``name`` (see ``PLANNERS``) from keyword arguments."""
    return planner_class(name)(**kwargs)
