"""The learned controllers as `make_controller` builds them: each meta-training condition
planned in its own stance, a model refused on another robot, and the errors a user meets
for a bad name, option or settings file, each naming what to change."""

import json
import re
import shutil

import numpy as np
import pytest

from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.blocks.controllers.meta_adapter import (
    load_meta_controller,
    resolve_meta_model,
    shipped_meta_models,
)
from drake_metaloco.blocks.controllers.mpc import shipped_experts
from drake_metaloco.learning.meta.adaptation import AdaptationConfig
from drake_metaloco.learning.planning.options import PLANNER_OPTION_NAMES
from drake_metaloco.robots import robot_description


def test_the_three_legs_meta_controller_plans_each_condition_in_its_stance():
    meta = make_controller("meta:three_legs")
    settings = json.loads((resolve_meta_model("three_legs") / "meta.json").read_text())
    stances = settings["condition_nominal_joint_positions"]
    robot, half_range = meta.robot, meta.mpc.config.action_half_range
    limits = meta.mpc.condition_action_limits()
    assert len(limits) == len(meta.adapter.condition_names) == len(stances)
    for name, (lower, upper) in zip(meta.adapter.condition_names, limits, strict=True):
        expected_lower, expected_upper = robot.action_limits(half_range, stances[name])
        assert np.allclose(lower, expected_lower) and np.allclose(upper, expected_upper), name
    nominal_lower, _ = robot.action_limits(half_range, None)
    assert not np.allclose(limits[1][0], nominal_lower)  # a three-legged stance, not the pose


def test_a_model_of_another_robot_is_refused_and_taken_for_its_own():
    a1 = robot_description("a1")
    for spec in ("meta:a1_three_conditions", "expert:a1"):
        with pytest.raises(ControllerError, match="is a model of the a1 robot; this scenario's"):
            make_controller(spec)
        assert make_controller(spec, robot=a1).robot.name == "a1"


def test_an_unknown_option_lists_the_options_of_its_kind():
    with pytest.raises(ControllerError) as refused:
        make_controller("expert:default?bogus=1")
    assert str(refused.value) == (
        "bad expert option 'bogus=1'; options are KEY=VALUE with KEY one of "
        f"{', '.join(PLANNER_OPTION_NAMES)} (the planner's) or hip_roll_out, hip_pitch_out, "
        "acceleration_scale_after_loss (the box centre's, the recovery's)"
    )
    with pytest.raises(ControllerError) as refused:
        make_controller("meta:three_legs?bogus=1")
    adapter_keys = ", ".join(AdaptationConfig.__dataclass_fields__)
    assert str(refused.value) == (
        "bad meta controller option 'bogus=1'; options are KEY=VALUE with KEY one of "
        f"{adapter_keys} (the adapter's) or {', '.join(PLANNER_OPTION_NAMES)} (the planner's)"
    )


def test_options_of_both_kinds_reach_the_adapter_and_the_planner():
    meta = make_controller("meta:three_legs?window=7&horizon=12&population=50")
    assert meta.adapter.config.window == 7
    assert meta.mpc.config.planner_options["horizon"] == 12
    assert meta.mpc.config.planner_options["population"] == 50
    with pytest.raises(ControllerError, match=r"^meta controller option window needs an integer"):
        make_controller("meta:three_legs?window=seven")


@pytest.mark.parametrize(
    ("spec", "what", "marker", "shipped"),
    [
        ("expert:no_such", "expert", "model.pt", shipped_experts),
        ("meta:no_such", "meta-trained model", "meta_model.pt", shipped_meta_models),
    ],
)
def test_an_unknown_model_lists_the_shipped_ones(spec, what, marker, shipped):
    with pytest.raises(ControllerError) as refused:
        make_controller(spec)
    assert str(refused.value) == (
        f"no {what} 'no_such': not a shipped one ({', '.join(shipped())}) nor a directory "
        f"holding {marker}"
    )


@pytest.fixture
def meta_folder(tmp_path):
    """A copy of the three-legs meta-model whose meta.json a test may break."""
    source = resolve_meta_model("three_legs")
    for name in ("meta_model.pt", "meta.json"):
        shutil.copy(source / name, tmp_path / name)
    return tmp_path


def _break(folder, **changes):
    path = folder / "meta.json"
    settings = json.loads(path.read_text())
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            settings[section][field] = value
        elif value is None:
            settings.pop(section)
        else:
            settings[section] = value
    path.write_text(json.dumps(settings))


def test_a_meta_model_folder_loads_on_the_cpu_by_default(meta_folder):
    meta = load_meta_controller(meta_folder)
    assert meta.robot.name == "spotmicro"
    assert str(next(meta.mpc.model.parameters()).device) == "cpu"


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"adaptation__window": "five"}, "adaptation.window must be an integer"),
        ({"condition_nominal_joint_positions": [0.0]}, "must be a mapping, got [0.0]"),
        (
            {"condition_nominal_joint_positions": {"default": None}},
            "condition_nominal_joint_positions has no 'amputation'",
        ),
        (
            {"condition_nominal_joint_positions": {"default": None, "amputation": [0.0] * 3}},
            "the box centre of 'amputation' needs 12 finite joint angles",
        ),
    ],
)
def test_a_broken_settings_file_is_refused_naming_the_field(meta_folder, changes, message):
    _break(meta_folder, **changes)
    with pytest.raises(ValueError, match=re.escape(message)) as refused:
        load_meta_controller(meta_folder)
    assert str(meta_folder / "meta.json") in str(refused.value)
