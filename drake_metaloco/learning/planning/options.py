"""The planners by name, the options each takes, its default budget, and the one check of
a planner and its options.

A planner's options are its constructor's keyword arguments (its own and its bases'),
less those the MPC sets itself; each is typed as its default. A recipe's `mpc`, a model
folder's settings file and a controller's `?KEY=VALUE` all go through
`checked_planner_options`. A planner's default budget is its `budget_options` at their
defaults, so each number is written once, in the planner's signature.
"""

from __future__ import annotations

import inspect
from typing import Any

from drake_metaloco.learning.planning.icem import ICEMPlanner
from drake_metaloco.learning.planning.planners import (
    CrossEntropyPlanner,
    MPPIPlanner,
    Planner,
    RandomShootingPlanner,
)
from drake_metaloco.learning.settings import RecipeError, typed_option

PLANNERS: dict[str, type[Planner]] = {
    "random_shooting": RandomShootingPlanner,
    "cem": CrossEntropyPlanner,
    "mppi": MPPIPlanner,
    "icem": ICEMPlanner,
}

#: The planner an MPC uses unless told otherwise.
DEFAULT_PLANNER = "cem"

# Constructor arguments the MPC sets itself (where it runs, its random draws, the std
# from the action box): not options a setting may give.
_SET_BY_THE_MPC = ("device", "generator", "seed", "initial_std")


def planner_class(planner: Any) -> type[Planner]:
    """The class of the planner called `planner`; a RecipeError listing the valid names."""
    if not isinstance(planner, str) or planner not in PLANNERS:  # a list is not hashable
        raise RecipeError(f"unknown planner {planner!r}; valid: {', '.join(sorted(PLANNERS))}")
    return PLANNERS[planner]


def planner_option_defaults(planner: str) -> dict[str, Any]:
    """The options the planner called `planner` takes, and their defaults."""
    defaults = {}
    for klass in reversed(planner_class(planner).__mro__):
        if "__init__" in vars(klass):
            defaults |= {
                name: parameter.default
                for name, parameter in inspect.signature(klass.__init__).parameters.items()
                if parameter.default is not parameter.empty
            }
    for name in _SET_BY_THE_MPC:
        defaults.pop(name, None)
    return defaults


#: What a learned controller's `?KEY=VALUE` may set on its planner: `planner` and the
#: options of every planner.
PLANNER_OPTION_NAMES: tuple[str, ...] = tuple(
    sorted({"planner"}.union(*map(planner_option_defaults, PLANNERS)))
)


def planner_budget(planner: str) -> dict[str, Any]:
    """The options the planner called `planner` trains and plans with unless told
    otherwise: its `budget_options` at their defaults."""
    defaults = planner_option_defaults(planner)
    return {name: defaults[name] for name in planner_class(planner).budget_options}


def checked_planner_options(planner: Any, options: dict[str, Any]) -> dict[str, Any]:
    """`options` for the planner called `planner`, each typed as its default (an integer
    where a number is wanted is taken); a RecipeError naming the planner or the option
    where either is unknown or a value is of the wrong type."""
    defaults = planner_option_defaults(planner)
    checked = {}
    for key, value in options.items():
        if key not in defaults:
            raise RecipeError(
                f"planner {planner!r} has no option {key!r}; its options: "
                f"{', '.join(sorted(defaults))}"
            )
        checked[key] = typed_option("planner option", key, value, defaults[key])
    return checked
