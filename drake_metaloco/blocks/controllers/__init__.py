"""The 50 Hz controllers, chosen by name.

Every controller is a System with input ports `observation` and
`commanded_forward_velocity` and an output port `desired_joint_positions`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from pydrake.systems.framework import System

from drake_metaloco.learning.planning.mpc_config import (
    MpcConfig,
    check_acceleration_scale,
    with_planner_overrides,
)
from drake_metaloco.learning.planning.options import PLANNER_OPTION_NAMES
from drake_metaloco.learning.settings import RecipeError, split_options, typed_option
from drake_metaloco.robots import RobotDescription, robot_description

SIMPLE_CONTROLLERS = ("stand", "random", "random_unconstrained")
#: The loss detector and the told experts (`blocks.controllers.any_leg`).
ANY_LEG = "any_leg"
#: One controller for the conditions it recognises: `any_leg` with a motor-fault
#: detector, planning with each blocked joint held where it is, and a knee locked far
#: from its nominal angle taken for a blocked motor rather than a lost leg.
ADAPTIVE = "adaptive"
ADAPTIVE_SETTINGS = {
    "meta": "four_conditions",
    "fault_aware": "true",
    "fault_stance": "true",
    "blocked_knee_offset_rad": "0.27",
}
ADAPTIVE_OPTIONS = "&".join(f"{key}={value}" for key, value in ADAPTIVE_SETTINGS.items())
LEARNED_PREFIXES = ("expert:", "meta:")
DEFAULT_CONTROLLER = "expert:default"


# The threading rule: one torch intra-op thread per controller unless a command's
# --threads says otherwise. Two threads on two cores collapse as soon as anything else
# runs (MPC step 20 -> 47 ms beside one busy process; one thread: 19.8 -> 20.5 ms, README).
DEFAULT_TORCH_THREADS = 1


def set_torch_threads(threads: int | None = None) -> int:
    """Applies the threading rule (`threads`, default `DEFAULT_TORCH_THREADS`)."""
    import torch

    from drake_metaloco.programs.cli import checked_threads

    try:  # from 1 to this machine's cores
        threads = checked_threads(DEFAULT_TORCH_THREADS if threads is None else int(threads))
    except ValueError as error:
        raise ControllerError(str(error)) from None
    torch.set_num_threads(threads)
    return threads


class ControllerError(ValueError):
    """An unknown controller or one whose files cannot be loaded."""


def controller_choices() -> str:
    return ", ".join(
        [
            *SIMPLE_CONTROLLERS,
            "expert:NAME|PATH[?PLANNER_OR_MPC_OPTION=VALUE&...]",
            "meta:NAME|PATH[?ADAPTER_OR_PLANNER_OPTION=VALUE&...]",
            f"{ANY_LEG}[?four_legged=LEG&DETECTOR_PLANNER_OR_MPC_OPTION=VALUE&...]",
            f"{ADAPTIVE}[?OPTION=VALUE&...] (any_leg?{ADAPTIVE_OPTIONS})",
        ]
    )


def make_controller(
    spec: str, *, device: str = "cpu", robot: RobotDescription | None = None
) -> System:
    """Builds the controller `spec` names, e.g. "stand", "random" or "expert:default",
    for `robot` (default: SpotMicro); a learned one must have been trained on it."""
    from drake_metaloco.blocks.controllers.simple import RandomController, StandController

    robot = robot if robot is not None else robot_description()
    if spec == "stand":
        return StandController(robot=robot)
    if spec == "random":
        return RandomController(constrained=True, robot=robot)
    if spec == "random_unconstrained":
        return RandomController(constrained=False, robot=robot)
    if spec.startswith("expert:"):
        return _make_expert(spec.removeprefix("expert:"), device=device, robot=robot)
    if spec.startswith("meta:"):
        return _make_meta(spec.removeprefix("meta:"), device=device, robot=robot)
    if spec == ADAPTIVE or spec.startswith(f"{ADAPTIVE}?"):
        options = "&".join(filter(None, [ADAPTIVE_OPTIONS, spec.removeprefix(ADAPTIVE)[1:]]))
        return _make_any_leg(options, device=device, robot=robot)
    if spec == ANY_LEG or spec.startswith(f"{ANY_LEG}?"):
        return _make_any_leg(
            spec.removeprefix(ANY_LEG).removeprefix("?"), device=device, robot=robot
        )
    raise ControllerError(f"unknown controller {spec!r}; valid controllers: {controller_choices()}")


#: A learned controller's `?KEY=VALUE` over where its four-legged box is centred: the
#: centre's feet spread outward (`RobotDescription.spread_stance`), in rad.
STANCE_OPTION_NAMES = ("hip_roll_out", "hip_pitch_out")
#: An expert told of a loss: `?acceleration_scale_after_loss=2` (`MpcConfig`'s).
AFTER_LOSS_OPTION = "acceleration_scale_after_loss"
#: The options over an expert's MPC settings besides its planner's.
MPC_OPTION_NAMES = (*STANCE_OPTION_NAMES, AFTER_LOSS_OPTION)
#: The most a stance option may turn a joint (rad): past it the box leaves the stance the
#: forward model was trained around by more than three times the box's own half-width.
MAX_STANCE_SPREAD_RAD = 0.3


def _with_stance_overrides(
    config: MpcConfig, overrides: dict[str, Any], robot: RobotDescription
) -> MpcConfig:
    """`config` with its box centre (its `nominal_joint_positions`, default the robot's
    nominal pose) spread by `hip_roll_out` and `hip_pitch_out` (rad, 0 where not given); a
    RecipeError naming the option where a value is not a number in
    ±`MAX_STANCE_SPREAD_RAD`."""
    if not overrides:
        return config
    spread = {}
    for name in STANCE_OPTION_NAMES:
        value = typed_option("stance option", name, overrides.get(name, 0.0), 0.0)
        if abs(value) > MAX_STANCE_SPREAD_RAD:
            raise RecipeError(
                f"stance option {name} must be within ±{MAX_STANCE_SPREAD_RAD} rad, got {value}"
            )
        spread[name] = value
    centre = robot.spread_stance(
        spread["hip_roll_out"], spread["hip_pitch_out"], config.nominal_joint_positions
    )
    return dataclasses.replace(config, nominal_joint_positions=tuple(float(v) for v in centre))


def with_mpc_overrides(
    config: MpcConfig, overrides: dict[str, Any], robot: RobotDescription
) -> MpcConfig:
    """`config` with the stance options (`_with_stance_overrides`) and
    `acceleration_scale_after_loss` of `overrides`; a RecipeError naming the option where a
    value is wrong, or where the scale is given to an expert not told of a loss."""
    stance = {name: overrides[name] for name in STANCE_OPTION_NAMES if name in overrides}
    config = _with_stance_overrides(config, stance, robot)
    if AFTER_LOSS_OPTION not in overrides:
        return config
    scale = typed_option("option", AFTER_LOSS_OPTION, overrides[AFTER_LOSS_OPTION], 1.0)
    check_acceleration_scale(scale, f"option {AFTER_LOSS_OPTION}")
    if config.stance_after_loss is None:
        raise RecipeError(
            f"option {AFTER_LOSS_OPTION} is for an expert told of a loss (one with "
            "stance_after_loss); this one is not"
        )
    return dataclasses.replace(config, acceleration_scale_after_loss=scale)


def _make_expert(spec: str, *, device: str, robot: RobotDescription) -> System:
    """`NAME|PATH`, optionally `?option=value&...` over its planner (`planner` and the
    planner's options) and its box's centre (`STANCE_OPTION_NAMES`), e.g.
    `expert:default?planner=icem&population=200&horizon=20` or
    `expert:default_pushed?hip_roll_out=0.15&hip_pitch_out=0.1`."""
    from drake_metaloco.blocks.controllers.mpc import (
        EXPERT_MODEL_FILE,
        MpcController,
        load_expert,
        resolve_expert,
        shipped_experts,
    )

    name_or_path, _, query = spec.partition("?")
    mpc_overrides, rest = split_options(query, MPC_OPTION_NAMES)
    planner_overrides, rest = split_options("&".join(rest), PLANNER_OPTION_NAMES)
    if rest:
        raise ControllerError(
            f"bad expert option {rest[0]!r}; options are KEY=VALUE with KEY one of "
            f"{', '.join(PLANNER_OPTION_NAMES)} (the planner's) or "
            f"{', '.join(MPC_OPTION_NAMES)} (the box centre's, the recovery's)"
        )

    def build(directory):
        model, config = load_expert(directory, device=device, robot=robot)
        config = with_planner_overrides(config, planner_overrides)
        config = with_mpc_overrides(config, mpc_overrides, robot)
        return MpcController(model, config, device=device, robot=robot)

    return _load_learned(
        name_or_path, "expert", EXPERT_MODEL_FILE, resolve_expert, shipped_experts, build
    )


def _make_any_leg(query: str, *, device: str, robot: RobotDescription) -> System:
    """The shipped told experts behind the loss detector, with `?four_legged=LEG` (whose
    four-legged gait walks before a loss), the detector's settings
    (`LegLossDetectorConfig`, e.g. `confirm_with_position=true`), planner options over
    the experts' (default `ANY_LEG_PLANNER`) and stance options over their four-legged box
    (`STANCE_OPTION_NAMES`), and `acceleration_scale_after_loss` for every told expert
    (default `ANY_LEG_MPC_OPTIONS`), e.g. `any_leg?four_legged=rear_left&horizon=20`;
    the told experts are the SpotMicro's (another robot gets an error saying so)."""

    from drake_metaloco.blocks.controllers.any_leg import (
        ANY_LEG_EXPERTS,
        ANY_LEG_FOUR_LEGGED,
        ANY_LEG_MPC_OPTIONS,
        ANY_LEG_PLANNER,
        LegLossController,
    )
    from drake_metaloco.blocks.controllers.mpc import load_expert, resolve_expert
    from drake_metaloco.blocks.leg_loss_detector import LegLossDetectorConfig

    detector_defaults = LegLossDetectorConfig()
    detector_keys = tuple(field.name for field in dataclasses.fields(LegLossDetectorConfig))
    chosen, rest = split_options(
        query,
        (
            "four_legged",
            "hold_first_step",
            "fault_aware",
            "fault_stance",
            "meta",
            "nominal_in",
            *detector_keys,
        ),
    )
    mpc_overrides, rest = split_options("&".join(rest), MPC_OPTION_NAMES)
    planner_overrides, rest = split_options("&".join(rest), PLANNER_OPTION_NAMES)
    if rest:
        raise ControllerError(
            f"bad {ANY_LEG} option {rest[0]!r}; options are KEY=VALUE with KEY four_legged, "
            "hold_first_step, fault_aware, fault_stance, meta (a meta-model walking on four legs), "
            f"one of {', '.join(detector_keys)} (the detector's), "
            f"{', '.join(PLANNER_OPTION_NAMES)} (the planner's) or "
            f"{', '.join(MPC_OPTION_NAMES)} (the four-legged box centre's, the recovery's)"
        )
    four_legged = str(chosen.pop("four_legged", ANY_LEG_FOUR_LEGGED))
    centers = None
    meta = chosen.pop("meta", None)
    nominal_in = str(chosen.pop("nominal_in", ""))
    try:
        hold_first_step = typed_option(
            "option", "hold_first_step", chosen.pop("hold_first_step", True), True
        )
        fault_aware = typed_option("option", "fault_aware", chosen.pop("fault_aware", False), True)
        fault_stance = typed_option(
            "option", "fault_stance", chosen.pop("fault_stance", False), True
        )
        detector = LegLossDetectorConfig(
            **{
                key: typed_option("option", key, value, getattr(detector_defaults, key))
                for key, value in chosen.items()
            }
        )
    except (RecipeError, ValueError) as error:
        raise ControllerError(f"{ANY_LEG}: {error}") from None
    experts = {}
    try:
        for leg, name in ANY_LEG_EXPERTS.items():
            model, config = load_expert(resolve_expert(name), device=device, robot=robot)
            config = with_planner_overrides(config, ANY_LEG_PLANNER | planner_overrides)
            overrides = ANY_LEG_MPC_OPTIONS.get(leg, {}) | mpc_overrides
            experts[leg] = (model, with_mpc_overrides(config, overrides, robot))
        four_legged_meta = None
        if meta is not None:
            from drake_metaloco.blocks.controllers.meta_adapter import (
                load_meta_parts,
                resolve_meta_model,
            )

            meta_model, own, adaptation, _ = load_meta_parts(
                resolve_meta_model(str(meta)),
                device=device,
                planner_overrides=planner_overrides,
                robot=robot,
            )
            stance = {k: v for k, v in mpc_overrides.items() if k in STANCE_OPTION_NAMES}
            walking = _with_stance_overrides(own, stance, robot)
            four_legged_meta = (meta_model, walking, adaptation)
            centers = _meta_condition_centers(
                tuple(meta_model.condition_names), nominal_in, own, walking, robot
            )
        return LegLossController(
            experts,
            four_legged=four_legged,
            four_legged_meta=four_legged_meta,
            condition_centers=centers,
            hold_first_step=hold_first_step,
            fault_aware=fault_aware,
            fault_stance=fault_stance,
            detector_config=detector,
            device=device,
            robot=robot,
        )
    except (ValueError, TypeError, FileNotFoundError) as error:  # RecipeError too
        raise ControllerError(f"cannot build {ANY_LEG}: {error}") from None


def _meta_condition_centers(
    names: tuple[str, ...],
    nominal_in: str,
    nominal: MpcConfig,
    walking: MpcConfig,
    robot: RobotDescription,
) -> list[tuple[float, ...] | None] | None:
    """The four-legged box centre per condition of a meta-model: the stance options'
    (`walking`) except in the conditions `nominal_in` names ('+'-separated), which keep
    the meta-model's own (`nominal`); None where no condition is named."""
    chosen = [name for name in nominal_in.split("+") if name]
    unknown = sorted(set(chosen) - set(names))
    if unknown:
        raise ControllerError(
            f"nominal_in names {', '.join(unknown)}; the meta-model's conditions "
            f"are {', '.join(names)}"
        )
    if not chosen:
        return None
    own = nominal.nominal_joint_positions or tuple(
        float(v) for v in robot.nominal_joint_positions()
    )
    return [own if name in chosen else walking.nominal_joint_positions for name in names]


def _make_meta(spec: str, *, device: str, robot: RobotDescription) -> System:
    """`NAME|PATH`, optionally `?option=value&...` over the adapter's settings or the
    planner's (as for an expert; a name both have is the adapter's), e.g.
    `meta:four_conditions?inner_steps=0&choose_condition=false` (adaptation off)."""
    from drake_metaloco.blocks.controllers.meta_adapter import (
        META_MODEL_FILE,
        load_meta_controller,
        resolve_meta_model,
        shipped_meta_models,
    )
    from drake_metaloco.learning.meta.adaptation import AdaptationConfig

    name_or_path, _, query = spec.partition("?")
    adapter_keys = tuple(field.name for field in dataclasses.fields(AdaptationConfig))
    adapter_values, rest = split_options(query, adapter_keys)  # a name both have: the adapter's
    planner_overrides, rest = split_options("&".join(rest), PLANNER_OPTION_NAMES)
    if rest:
        raise ControllerError(
            f"bad meta controller option {rest[0]!r}; options are KEY=VALUE with KEY one of "
            f"{', '.join(adapter_keys)} (the adapter's) or {', '.join(PLANNER_OPTION_NAMES)} "
            "(the planner's)"
        )
    defaults = AdaptationConfig()
    try:
        overrides = {
            key: typed_option("meta controller option", key, value, getattr(defaults, key))
            for key, value in adapter_values.items()
        }
    except RecipeError as error:
        raise ControllerError(str(error)) from None
    return _load_learned(
        name_or_path,
        "meta-trained model",
        META_MODEL_FILE,
        resolve_meta_model,
        shipped_meta_models,
        lambda directory: load_meta_controller(
            directory,
            device=device,
            adaptation_overrides=overrides,
            planner_overrides=planner_overrides,
            robot=robot,
        ),
    )


def _load_learned(name_or_path, what, marker_file, resolve, shipped, build) -> System:
    """Resolves a shipped name or a directory and builds it, with errors users can act on."""
    try:
        directory = resolve(name_or_path)
    except FileNotFoundError:
        names = ", ".join(shipped()) or "none shipped"
        raise ControllerError(
            f"no {what} {name_or_path!r}: not a shipped one ({names}) nor a directory "
            f"holding {marker_file}"
        ) from None
    try:
        return build(directory)
    except (ValueError, TypeError) as error:
        raise ControllerError(f"cannot load {what} {name_or_path!r}: {error}") from None
