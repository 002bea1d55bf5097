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


#: The range of each size option: the shipped planners use horizons of 10 to 25,
#: populations of 100 to 1000 and 1 to 4 iterations.
SIZE_RANGES = {
    "horizon": (1, 1000),
    "population": (2, 100_000),
    "num_sequences": (1, 1_000_000),
    "iterations": (1, 1000),
}

#: Model rows one control step may evaluate (candidates × horizon × iterations): the
#: shipped planners use 1 000 to 10 000; beyond this a step's tensors outgrow memory
#: (each row holds a state, an action and their rewards: about 200 bytes).
MAX_MODEL_ROWS_PER_STEP = 1_000_000


def checked_planner_options(planner: Any, options: dict[str, Any]) -> dict[str, Any]:
    """`options` for the planner called `planner`, each typed as its default (an integer
    where a number is wanted is taken) and each size in its `SIZE_RANGES`; a RecipeError
    naming the planner or the option where either is unknown or a value is of the wrong
    type or out of range. The sizes together: `check_planner_budget`."""
    defaults = planner_option_defaults(planner)
    checked = {}
    for key, value in options.items():
        if key not in defaults:
            raise RecipeError(
                f"planner {planner!r} has no option {key!r}; its options: "
                f"{', '.join(sorted(defaults))}"
            )
        checked[key] = typed_option("planner option", key, value, defaults[key])
        if key in SIZE_RANGES:
            low, high = SIZE_RANGES[key]
            if not low <= checked[key] <= high:
                raise RecipeError(f"planner option {key} must be in [{low}, {high}], got {value}")
    return checked


def check_planner_budget(planner: Any, options: dict[str, Any]) -> None:
    """A RecipeError unless the planner called `planner` with the (checked) `options`
    evaluates at most MAX_MODEL_ROWS_PER_STEP model rows per step, estimated as
    candidates × horizon × iterations before anything is allocated."""
    sizes = planner_option_defaults(planner) | options
    candidates = sizes.get("population", sizes.get("num_sequences", 1))
    rows = candidates * sizes.get("horizon", 1) * sizes.get("iterations", 1)
    if rows > MAX_MODEL_ROWS_PER_STEP:
        named = {key: sizes[key] for key in SIZE_RANGES if key in sizes}
        raise RecipeError(
            f"the planner's options {named} make about {rows} model rows per step; at most "
            f"{MAX_MODEL_ROWS_PER_STEP} (candidates × horizon × iterations)"
        )
