"""The any-leg controller: the detector's flag picks the told expert of that leg, a leg with
no expert of its own plans the mirror image of its mirror leg's, and a switch into the
mirror image mirrors the warm start."""

import numpy as np
import pytest
import torch

from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.blocks.controllers.any_leg import (
    ANY_LEG_AUTHORS_LIMITS,
    ANY_LEG_FASTER_RECOVERY,
    LegLossMpc,
)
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
        ("any_leg?confirm_with_position=maybe", "confirm_with_position needs true or false"),
        ("any_leg?moved_target_rad=-1", "moved_target_rad must be > 0"),
        ("any_leg?still_velocity_rad_s=NaN", "still_velocity_rad_s needs a finite number"),
        ("any_leg?hip_pitch_out=1", "hip_pitch_out must be within ±0.3 rad"),
        ("any_leg?acceleration_scale_after_loss=11", r"acceleration_scale_after_loss must be in"),
        ("any_leg?hold_first_step=maybe", "hold_first_step needs true or false"),
    ],
)
def test_bad_any_leg_options_are_refused_by_name(spec, message):
    with pytest.raises(ControllerError, match=message):
        make_controller(spec)


def test_stance_options_spread_the_four_legged_box_and_leave_the_three_legged_ones():
    plain = make_controller(f"any_leg?{TINY}").mpc
    spread = make_controller(f"any_leg?{TINY}&hip_roll_out=0.1&hip_pitch_out=0.05").mpc

    def centre(member) -> np.ndarray:
        return ((member.planner.sampler.lower + member.planner.sampler.upper) / 2).numpy()

    walking = centre(spread.member_for(_one_hot(None)))
    np.testing.assert_allclose(walking, ROBOT.spread_stance(0.1, 0.05), atol=1e-6)
    assert not np.allclose(walking, centre(plain.member_for(_one_hot(None))))
    for leg in ROBOT.leg_names:
        np.testing.assert_array_equal(
            centre(spread.member_for(_one_hot(leg))), centre(plain.member_for(_one_hot(leg)))
        )


def _assert_scaled(fast, plain, scale: float) -> None:
    """`fast`'s sampler has `plain`'s limits with the acceleration scaled by `scale`."""
    assert torch.allclose(
        fast.planner.sampler.max_acceleration, scale * plain.planner.sampler.max_acceleration
    )
    assert torch.allclose(fast.planner.sampler.max_jerk, scale**2 * plain.planner.sampler.max_jerk)
    assert torch.equal(fast.planner.sampler.max_velocity, plain.planner.sampler.max_velocity)


def test_an_acceleration_scale_makes_its_targets_accelerate_faster_after_a_loss_only():
    chosen = make_controller(f"any_leg?{TINY}&{ANY_LEG_FASTER_RECOVERY}").mpc
    authors = make_controller(f"any_leg?{TINY}&{ANY_LEG_AUTHORS_LIMITS}").mpc
    for leg in [None, *ROBOT.leg_names]:
        fast, plain = chosen.member_for(_one_hot(leg)), authors.member_for(_one_hot(leg))
        _assert_scaled(fast, plain, 1.0 if leg is None else 2.0)  # on four legs: the authors'
    assert float(plain.planner.sampler.max_acceleration[0]) == 80.0


def test_by_default_the_front_legs_move_faster_after_a_loss_and_the_rear_legs_do_not():
    default = make_controller(f"any_leg?{TINY}").mpc
    authors = make_controller(f"any_leg?{TINY}&{ANY_LEG_AUTHORS_LIMITS}").mpc
    for leg in [None, *ROBOT.leg_names]:
        scale = 2.0 if leg is not None and ROBOT.leg(leg).end == "front" else 1.0
        _assert_scaled(default.member_for(_one_hot(leg)), authors.member_for(_one_hot(leg)), scale)


def test_in_a_scenario_the_loss_is_found_at_once_and_never_on_four_legs():
    scenario = load_scenario("default", text="{amputations: [{leg: rear_right, start_s: 0.5}]}")
    controller = make_controller(f"any_leg?{TINY}")
    log = EpisodeRunner(MakeScenarioDiagram(scenario, controller)).run(
        duration_s=0.8, seed=4, stop_on_fall=False
    )
    assert log.extras["lost_leg_detected"] == "rear_right"
    # At the first step from the loss on at which the knee's target moves, or the next
    # (a target resting at its box's edge says nothing: a robot standing still is not judged).
    knee_targets = log.actions[:, ROBOT.knee_indices[ROBOT.leg_names.index("rear_right")]]
    moves = np.flatnonzero(np.abs(np.diff(knee_targets)) >= 5e-3) + 1
    loss_step = 25
    first_move = moves[moves >= loss_step][0]
    found_step = round(log.extras["lost_leg_detected_at_s"] / 0.02)
    assert loss_step <= found_step <= first_move + 1
    intact = make_controller(f"any_leg?{TINY}")
    intact = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), intact)).run(
        duration_s=0.8, seed=4, stop_on_fall=False
    )
    assert intact.extras["lost_leg_detected"] is None


def test_holding_the_first_step_finds_a_leg_missing_from_the_start_at_the_next_step():
    scenario = load_scenario("amputation", text="{amputations: [{leg: rear_left, start_s: 0.0}]}")
    held = make_controller(f"any_leg?{TINY}&hold_first_step=true")
    log = EpisodeRunner(MakeScenarioDiagram(scenario, held)).run(
        duration_s=0.1, seed=3, stop_on_fall=False
    )
    # The first targets: the nominal pose, each knee's moved by twice the detector's
    # threshold (and nothing planned blind); the loss found at the step after.
    nudge = np.zeros(ROBOT.num_joints)
    nudge[ROBOT.knee_indices] = 2 * 5e-3
    np.testing.assert_allclose(log.actions[0], ROBOT.nominal_joint_positions() + nudge)
    assert not np.allclose(log.actions[1], log.actions[0], atol=1e-3)  # planned from then on
    assert log.extras["lost_leg_detected"] == "rear_left"
    assert abs(log.extras["lost_leg_detected_at_s"] - 0.02) < 1e-9
    intact = make_controller(f"any_leg?{TINY}&hold_first_step=true")
    intact = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), intact)).run(
        duration_s=0.8, seed=4, stop_on_fall=False
    )
    assert intact.extras["lost_leg_detected"] is None


def _actions(controller, leg_lost_at_s: float, duration_s: float = 0.5) -> np.ndarray:
    text = f"{{amputations: [{{leg: front_right, start_s: {leg_lost_at_s}}}]}}"
    scenario = load_scenario("default", text=text)
    log = EpisodeRunner(MakeScenarioDiagram(scenario, controller)).run(
        duration_s=duration_s, seed=5, stop_on_fall=False
    )
    return log.actions


def test_the_controller_acts_on_the_loss_when_the_detector_finds_it():
    from drake_metaloco.blocks.controllers.any_leg import ANY_LEG_EXPERTS, LegLossController
    from drake_metaloco.blocks.leg_loss_detector import LegLossDetectorConfig

    def experts():
        chosen = {}
        for leg, name in ANY_LEG_EXPERTS.items():
            model, config = load_expert(resolve_expert(name))
            chosen[leg] = (
                model,
                with_planner_overrides(config, {"population": 16, "iterations": 1, "horizon": 3}),
            )
        return chosen

    told = _actions(make_controller(f"expert:{ANY_LEG_EXPERTS['front_right']}?{TINY}"), 0.3)
    found_at_once = _actions(LegLossController(experts(), hold_first_step=False), 0.3)
    # Found at the loss's own step: the same actions as the expert told of it.
    np.testing.assert_allclose(found_at_once, told, atol=1e-9)
    # Confirmed by the position: the same up to the loss, a step later from then on.
    later = LegLossDetectorConfig(confirm_with_position=True)
    confirmed = _actions(
        LegLossController(experts(), hold_first_step=False, detector_config=later), 0.3
    )
    loss_step = 15
    np.testing.assert_allclose(confirmed[:loss_step], told[:loss_step], atol=1e-9)
    assert not np.allclose(confirmed[loss_step], told[loss_step], atol=1e-6)


def test_the_adaptive_controller_holds_a_blocked_joint_where_it_is_and_loses_no_leg():
    # The rear-left hip pitch: no model was trained on a fault there (nor on its mirror's).
    text = "{motor_faults: [{joint: rear_left_hip_pitch, angle_rad: 0.5, start_s: 0.3}]}"
    scenario = load_scenario("default", text=text)
    log = EpisodeRunner(MakeScenarioDiagram(scenario, make_controller(f"adaptive?{TINY}"))).run(
        duration_s=0.5, seed=4, stop_on_fall=False
    )
    assert log.extras["blocked_joint_detected"] == "rear_left_hip_pitch"
    assert log.extras["blocked_joint_detected_at_s"] == pytest.approx(0.3)
    assert log.extras["lost_leg_detected"] is None
    joint = ROBOT.joint_index("rear_left_hip_pitch")
    found = round(0.3 / 0.02)
    assert not np.allclose(log.actions[:found, joint], 0.5)  # walked freely before
    np.testing.assert_allclose(log.actions[found:, joint], 0.5, atol=1e-6)


def test_the_adaptive_controller_still_finds_a_lost_leg():
    scenario = load_scenario("default", text="{amputations: [{leg: rear_right, start_s: 0.3}]}")
    # Each planner keeps its horizon (the meta-model's 10, the told experts' 15): the warm
    # start of one does not fit the other.
    controller = make_controller("adaptive?population=16&iterations=1")
    log = EpisodeRunner(MakeScenarioDiagram(scenario, controller)).run(
        duration_s=0.5, seed=4, stop_on_fall=False
    )
    assert log.extras["lost_leg_detected"] == "rear_right"
    assert log.extras["blocked_joint_detected"] is None  # its locked knee is the loss's


@pytest.mark.parametrize(
    "spec, message",
    [
        ("adaptive?fault_aware=maybe", "fault_aware needs true or false"),
        ("adaptive?blocked_knee_offset_rad=-1", "blocked_knee_offset_rad must be > 0"),
        ("adaptive?meta=nowhere", "nowhere"),
    ],
)
def test_bad_adaptive_options_are_refused_by_name(spec, message):
    with pytest.raises(ControllerError, match=message):
        make_controller(spec)


def _adaptive_actions(controller, condition: str, steps: int = 6) -> np.ndarray:
    """The four-legged MPC's actions over `steps` steps while its adapter reports
    `condition` (a fixed `adapted_model`), from the nominal pose."""
    import dataclasses

    adapter, mpc = controller.adapter, controller.mpc
    adapted = adapter.GetOutputPort("adapted_model").Eval(adapter.CreateDefaultContext())
    index = adapter.condition_names.index(condition)
    adapted = dataclasses.replace(adapted, condition_index=index, condition_name=condition)
    context = mpc.CreateDefaultContext()
    mpc.GetInputPort("adapted_model").FixValue(context, adapted)
    mpc.GetInputPort("blocked_joints").FixValue(context, np.zeros(ROBOT.num_joints))
    actions = []
    for step in range(steps):
        actions.append(_step(mpc, context, _observation(), None, step * 0.02))
    return np.array(actions)


def test_nominal_in_keeps_the_meta_models_box_while_its_adapter_finds_that_condition():
    controller = make_controller(f"adaptive?{TINY}&hip_roll_out=0.3&nominal_in=slippery")
    hip_roll = ROBOT.joint_index("front_left_hip_roll")
    spread = _adaptive_actions(controller, "default")[-1, hip_roll]
    nominal = _adaptive_actions(controller, "slippery")[-1, hip_roll]
    assert 0.2 - 1e-6 <= spread <= 0.4 + 1e-6  # the spread box: 0.3 ± 0.1 rad
    assert -0.1 - 1e-6 <= nominal <= 0.1 + 1e-6  # the meta-model's own: 0 ± 0.1 rad


def test_nominal_in_refuses_a_condition_the_meta_model_does_not_have():
    with pytest.raises(ControllerError, match="nominal_in names icy; the meta-model's"):
        make_controller("adaptive?nominal_in=icy")


def test_a_warm_start_of_another_horizon_is_cut_or_held_at_its_last_step():
    from types import SimpleNamespace

    from drake_metaloco.blocks.controllers.any_leg import _fitting

    plan = torch.arange(2 * 10 * 3, dtype=torch.float32).reshape(2, 10, 3)
    longer = _fitting(plan, SimpleNamespace(horizon=15))
    assert longer.shape == (2, 15, 3)
    torch.testing.assert_close(longer[:, :10], plan)
    torch.testing.assert_close(longer[:, 10:], plan[:, -1:].expand(2, 5, 3))
    torch.testing.assert_close(_fitting(plan, SimpleNamespace(horizon=4)), plan[:, :4])
    assert _fitting(plan, SimpleNamespace(horizon=10)) is plan
    assert _fitting(None, SimpleNamespace(horizon=15)) is None
