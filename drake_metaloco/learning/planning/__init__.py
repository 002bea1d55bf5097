"""Sampling-based MPC: action sampling, the reward, roll-outs and the planners by name."""

from typing import Any

from drake_metaloco.learning.planning.icem import ICEMPlanner
from drake_metaloco.learning.planning.planners import (
    CrossEntropyPlanner,
    MPPIPlanner,
    Planner,
    RandomShootingPlanner,
)

PLANNERS: dict[str, type[Planner]] = {
    "random_shooting": RandomShootingPlanner,
    "cem": CrossEntropyPlanner,
    "mppi": MPPIPlanner,
    "icem": ICEMPlanner,
}


def make_planner(name: str, **kwargs: Any) -> Planner:
    """Build the planner called ``name`` (see ``PLANNERS``) from keyword arguments."""
    try:
        planner_class = PLANNERS[name]
    except KeyError:
        valid = ", ".join(sorted(PLANNERS))
        raise ValueError(f"unknown planner {name!r}; valid names: {valid}") from None
    return planner_class(**kwargs)
