"""Named semantic mutants: each breaks the robot the way a slip of the pen would, and the
behaviour test that guards against it must fail.

A mutant replaces one snippet of one production function's source (checked to occur
exactly once, so that a change of the code shows here as a failure to update the
mutant, not as a silently dead one), compiles it in that function's module and
monkeypatches it in for the test. These are the breakages that once passed every test
(issue 25): the command's sign flipped in the MPC, the warm start dropped, the adapted
model not reaching the MPC, `has_fallen` always false, and iCEM's carried elites, kept
elites and mean candidate removed from `_plan`; and a push applied the wrong way.
"""

import __future__

import importlib
import inspect
import sys
import textwrap
from pathlib import Path

import pytest
import test_falls
import test_meta_adaptation
import test_pushes
import test_walking

from drake_metaloco import episode as episode_module
from drake_metaloco.blocks.controllers.meta_adapter import MetaAdapterSystem
from drake_metaloco.blocks.controllers.mpc import MpcController
from drake_metaloco.blocks.perturbations.push import BaseForceSchedule
from drake_metaloco.learning.planning.icem import ICEMPlanner

LEARNING_TESTS = Path(__file__).resolve().parents[1] / "learning"


def mutate(monkeypatch, function, old: str, new: str) -> None:
    """Monkeypatches `function` (a module function or a method) with `old` replaced by
    `new` in its source."""
    source = textwrap.dedent(inspect.getsource(function))
    assert "super()" not in source, "a recompiled function has no __class__ cell for super()"
    assert source.count(old) == 1, f"the mutant's snippet is not once in {function.__qualname__}"
    module = sys.modules[function.__module__]
    namespace = {}
    code = compile(
        source.replace(old, new),
        inspect.getsourcefile(function),
        "exec",
        flags=__future__.annotations.compiler_flag,
        dont_inherit=True,
    )
    exec(code, module.__dict__, namespace)
    owner_name, _, name = function.__qualname__.rpartition(".")
    owner = getattr(module, owner_name) if owner_name else module
    monkeypatch.setattr(owner, name, namespace[name])


def fails(test, *args, **kwargs) -> None:
    """Asserts that the behaviour test `test` fails (an AssertionError) under the mutant."""
    with pytest.raises(AssertionError):
        test(*args, **kwargs)


def test_a_flipped_command_sign_in_the_mpc_fails_the_walking_tests(monkeypatch, episode):
    mutate(
        monkeypatch,
        MpcController.NextAction,
        "command = float(self._command_port.Eval(context)[0])",
        "command = -float(self._command_port.Eval(context)[0])",
    )
    fails(
        test_walking.test_the_default_expert_walks_forward_at_a_fair_share_of_its_command,
        episode,
        0,
    )
    fails(test_walking.test_the_default_expert_walks_backward_when_told, episode, 0)


def test_a_dropped_warm_start_fails_the_walking_tests(monkeypatch, episode):
    mutate(
        monkeypatch,
        MpcController.NextAction,
        "planner.warm_start = context.get_abstract_state(self._warm_start_index).get_value()",
        "planner.warm_start = None",
    )
    fails(
        test_walking.test_the_default_expert_walks_forward_at_a_fair_share_of_its_command,
        episode,
        0,
    )
    fails(test_walking.test_the_default_expert_walks_backward_when_told, episode, 1)


def test_adapted_weights_not_loaded_into_the_mpc_fail_the_adaptation_test(monkeypatch, build):
    mutate(
        monkeypatch,
        MpcController.NextAction,
        "load_parameters_into(self._model, adapted.parameters, adapted.delta_normalization)",
        "adapted.parameters  # never loaded",
    )
    fails(
        test_meta_adaptation.test_the_mpc_plans_with_the_weights_the_adapter_found_a_step_before,
        build,
    )


def test_an_adapted_model_that_never_reaches_the_mpc_fails_the_adaptation_test(
    monkeypatch, episode
):
    # The adapter works but its output stays θ* with the default condition's latent.
    mutate(
        monkeypatch,
        MetaAdapterSystem._Adapt,
        "state.get_mutable_abstract_state(self._result_index).set_value(result)",
        "pass",
    )
    fails(test_meta_adaptation.test_an_episode_with_adaptation_differs_from_one_without, episode)


def test_has_fallen_always_false_fails_the_fall_tests(monkeypatch, episode):
    mutate(
        monkeypatch,
        episode_module.has_fallen,
        "return abs(observation[ROLL]) > FALL_TILT or abs(observation[PITCH]) > FALL_TILT",
        "return False",
    )
    fails(test_falls.test_a_side_blow_of_80_n_is_detected_as_a_fall_during_the_blow, episode)
    fails(test_falls.test_the_three_legged_stance_stands_where_the_nominal_pose_falls, "rear_left")


def test_a_push_applied_the_wrong_way_fails_the_push_tests(monkeypatch, episode):
    mutate(monkeypatch, BaseForceSchedule.force_at, "total += force", "total -= force")
    fails(test_pushes.test_a_push_moves_the_base_in_its_direction, episode, (0, 1))


@pytest.fixture
def icem_tests(monkeypatch):
    """tests/learning/test_icem.py (it imports its neighbours by name)."""
    monkeypatch.syspath_prepend(str(LEARNING_TESTS))
    return importlib.import_module("test_icem")


@pytest.mark.parametrize(
    ("old", "new", "test_name"),
    [
        pytest.param(
            "if iteration == 0 and carried is not None:",
            "if False:",
            "test_a_carried_elite_better_than_every_fresh_sample_is_the_plan",
            id="carried elites removed",
        ),
        pytest.param(
            "if iteration > 0 and elites is not None and self.num_kept:",
            "if False:",
            "test_the_elites_kept_from_an_iteration_are_scored_again_at_the_next",
            id="kept elites removed",
        ),
        pytest.param(
            "raw.append(mean.unsqueeze(1))",
            "pass  # the mean never scored",
            "test_the_mean_is_scored_at_the_last_iteration_and_is_the_plan_when_best",
            id="mean candidate removed",
        ),
    ],
)
def test_icem_without_a_part_of_its_plan_fails_that_parts_test(
    monkeypatch, icem_tests, old, new, test_name
):
    mutate(monkeypatch, ICEMPlanner._plan, old, new)
    fails(getattr(icem_tests, test_name))
