"""The any-leg controller: the detector's flag picks the told expert of that leg, a leg with
no expert of its own plans the mirror image of its mirror leg's, and a switch into the
mirror image mirrors the warm start."""

import numpy as np
import pytest
import torch

from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.blocks.controllers.any_leg import LegLossMpc
from drake_metaloco.blocks.controllers.mpc import load_expert, resolve_expert
from drake_metaloco.blocks.observation import action_mirror, observation_mirror
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.planning.mpc_config import with_planner_overrides
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import load_scenario

TINY = "population=16&iterations=1&horizon=3"
ROBOT = robot_description()


def _experts(**overrides):
    experts = {}
    for leg in ("front_right", "rear_left"):
        model, config = load_expert(resolve_expert(f"leg_loss_{leg}"))
        options = {"population": 16, "iterations": 1, "horizon": 3} | overrides
        experts[leg] = (model, with_planner_overrides(config, options))
    return experts


def _observation(seed: int = 0) -> np.ndarray:
    """A lopsided standing observation: the nominal pose, disturbed."""
    rng = np.random.default_rng(seed)
    observation = np.zeros(34)
    observation[:12] = ROBOT.nominal_joint_positions() + rng.normal(0, 0.05, 12)
    observation[12:] = rng.normal(0, 0.1, 22)
    observation[-1] = 0.17
    return observation


def _one_hot(leg: str | None) -> np.ndarray:
    flags = np.zeros(len(ROBOT.leg_names))
    if leg is not None:
        flags[ROBOT.leg_names.index(leg)] = 1.0
    return flags


def _step(mpc, context, observation, lost, time_s):
    context.SetTime(time_s)
    mpc.GetInputPort("observation").FixValue(context, observation)
    mpc.GetInputPort("commanded_forward_velocity").FixValue(context, [0.5])
    mpc.GetInputPort("lost_legs").FixValue(context, _one_hot(lost))
    updated = context.Clone()
    action = mpc.NextAction(context, mpc.action_history(context), updated.get_mutable_state())
    context.SetStateAndParametersFrom(updated)
    return action


@pytest.fixture(scope="module")
def mpc():
    return LegLossMpc(_experts(), four_legged="front_right")


def test_each_lost_leg_gets_its_own_expert_or_its_mirror_legs():
    mpc = LegLossMpc(_experts(), four_legged="rear_left")
    chosen = {leg: mpc.member_for(_one_hot(leg)) for leg in ROBOT.leg_names}
    assert {leg: (m.expert, m.mirrored) for leg, m in chosen.items()} == {
        "front_right": ("front_right", False),
        "front_left": ("front_right", True),
        "rear_left": ("rear_left", False),
        "rear_right": ("rear_left", True),
    }
    walking = mpc.member_for(_one_hot(None))
    assert (walking.expert, walking.mirrored) == ("rear_left", False)
    # Walking and after the loss: the same expert, different boxes.
    assert walking.planner is not chosen["rear_left"].planner
    assert not torch.allclose(
        walking.planner.sampler.lower, chosen["rear_left"].planner.sampler.lower
    )


def test_a_leg_with_no_expert_of_its_own_plans_the_mirror_image_of_its_mirror_legs(mpc):
    observation = _observation()
    front_left = _step(mpc, mpc.CreateDefaultContext(), observation, "front_left", 0.2)
    front_right = _step(
        mpc, mpc.CreateDefaultContext(), observation_mirror(ROBOT)(observation), "front_right", 0.2
    )
    np.testing.assert_allclose(front_left, action_mirror(ROBOT)(front_right), atol=1e-6)
    assert not np.allclose(front_left, front_right, atol=1e-3)


def test_a_switch_into_the_mirror_image_mirrors_the_warm_start(mpc):
    context = mpc.CreateDefaultContext()
    _step(mpc, context, _observation(1), None, 0.2)
    warm, mirrored = context.get_abstract_state(0).get_value()
    assert warm is not None and not mirrored
    history = mpc.action_history(context)
    action = _step(mpc, context, _observation(2), "rear_right", 0.22)
    # Written out: the rear-left expert's planner on the mirror image, warm start mirrored.
    planner = mpc.member_for(_one_hot("rear_left")).planner
    planner.generator.manual_seed(mpc.seed(context) * 1_000_003 + 11)
    planner.warm_start = action_mirror(ROBOT)(warm)
    expected = planner.plan(
        torch.tensor(observation_mirror(ROBOT)(_observation(2)), dtype=torch.float32),
        torch.tensor(action_mirror(ROBOT)(history), dtype=torch.float32),
        0.5,
    )
    np.testing.assert_allclose(action, action_mirror(ROBOT)(expected.double().numpy()), atol=1e-6)
    assert context.get_abstract_state(0).get_value()[1]  # now in the mirror image


def test_the_experts_must_cover_every_leg_and_be_told_of_a_loss():
    experts = _experts()
    with pytest.raises(ValueError, match="no expert for rear_left, rear_right"):
        LegLossMpc({"front_right": experts["front_right"]}, four_legged="front_right")
    with pytest.raises(ValueError, match="four_legged must be one of"):
        LegLossMpc(experts, four_legged="front_left")
    default = load_expert(resolve_expert("default"))
    with pytest.raises(ValueError, match="not told of a loss"):
        LegLossMpc(experts | {"rear_left": default}, four_legged="front_right")


@pytest.mark.parametrize(
    "spec, message",
    [
        ("any_leg?colour=red", "bad any_leg option 'colour=red'.*four_legged"),
        ("any_leg?four_legged=front_left", "four_legged must be one of front_right, rear_left"),
        ("any_leg?population=0", "population"),
    ],
)
def test_bad_any_leg_options_are_refused_by_name(spec, message):
    with pytest.raises(ControllerError, match=message):
        make_controller(spec)


def test_in_a_scenario_the_loss_is_found_one_step_after_it_and_never_on_four_legs():
    scenario = load_scenario("default", text="{amputations: [{leg: rear_right, start_s: 0.5}]}")
    controller = make_controller(f"any_leg?{TINY}")
    log = EpisodeRunner(MakeScenarioDiagram(scenario, controller)).run(
        duration_s=0.8, seed=4, stop_on_fall=False
    )
    assert log.extras["lost_leg_detected"] == "rear_right"
    assert log.extras["lost_leg_detected_at_s"] == pytest.approx(0.52)
    intact = make_controller(f"any_leg?{TINY}")
    intact = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), intact)).run(
        duration_s=0.8, seed=4, stop_on_fall=False
    )
    assert intact.extras["lost_leg_detected"] is None
