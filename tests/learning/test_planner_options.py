"""The one check of a planner and its options (learning/planning/options.py): what a recipe's
`mpc`, a model folder's settings and a controller's `?KEY=VALUE` may set."""

import pytest

from drake_metaloco.learning.planning.options import (
    PLANNER_OPTION_NAMES,
    PLANNERS,
    checked_planner_options,
    planner_budget,
    planner_option_defaults,
)
from drake_metaloco.learning.settings import RecipeError


def test_what_the_mpc_sets_itself_is_no_option():
    for planner in PLANNERS:
        defaults = planner_option_defaults(planner)
        assert {"device", "generator", "seed", "initial_std"}.isdisjoint(defaults)
        assert "horizon" in defaults
    assert "seed" not in PLANNER_OPTION_NAMES and "planner" in PLANNER_OPTION_NAMES
    with pytest.raises(RecipeError, match="planner 'cem' has no option 'seed'"):
        checked_planner_options("cem", {"seed": 3})


def test_an_unknown_option_is_refused_with_the_planners_options_listed():
    with pytest.raises(RecipeError) as refused:
        checked_planner_options("cem", {"populaton": 100})
    listed = str(refused.value).split("its options: ")[1].split(", ")
    assert listed == sorted(planner_option_defaults("cem"))


def test_each_option_is_typed_as_its_default():
    checked = checked_planner_options("icem", {"population": 64, "momentum": 0})
    assert checked == {"population": 64, "momentum": 0.0}
    assert type(checked["momentum"]) is float  # an integer where a number is wanted
    with pytest.raises(RecipeError, match="^planner option population needs an integer"):
        checked_planner_options("icem", {"population": 64.5})
    with pytest.raises(RecipeError, match="^planner option momentum needs a finite number"):
        checked_planner_options("icem", {"momentum": "high"})


def test_an_unknown_planner_is_refused_by_name():
    with pytest.raises(RecipeError, match="unknown planner 'cme'; valid: cem, icem, mppi"):
        checked_planner_options("cme", {})
    with pytest.raises(RecipeError, match="unknown planner"):
        planner_budget(["cem"])


def test_a_planners_budget_is_its_budget_options_at_their_defaults():
    assert planner_budget("cem") == {"population": 250, "iterations": 4, "horizon": 10}
    assert planner_budget("icem") == {"population": 100, "iterations": 3, "horizon": 10}
