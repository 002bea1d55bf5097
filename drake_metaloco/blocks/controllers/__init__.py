"""The 50 Hz controllers, chosen by name.

Every controller is a System with input ports `observation` and
`commanded_forward_velocity` and an output port `desired_joint_positions`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydrake.systems.framework import System

if TYPE_CHECKING:
    from drake_metaloco.learning.planning.mpc_config import MpcConfig

SIMPLE_CONTROLLERS = ("stand", "random", "random_unconstrained")
LEARNED_PREFIXES = ("expert:", "meta:")
DEFAULT_CONTROLLER = "expert:default"


# The threading rule: one torch intra-op thread per controller unless a command's
# --threads says otherwise. Two threads on two cores collapse as soon as anything else
# runs (MPC step 20 -> 47 ms beside one busy process; one thread: 19.8 -> 20.5 ms, README).
DEFAULT_TORCH_THREADS = 1


def set_torch_threads(threads: int | None = None) -> int:
    """Applies the threading rule (`threads`, default `DEFAULT_TORCH_THREADS`)."""
    import torch

    threads = DEFAULT_TORCH_THREADS if threads is None else int(threads)
    if threads < 1:
        raise ControllerError(f"--threads must be at least 1, got {threads}")
    torch.set_num_threads(threads)
    return threads


class ControllerError(ValueError):
    """An unknown controller or one whose files cannot be loaded."""


def controller_choices() -> str:
    return ", ".join(
        [
            *SIMPLE_CONTROLLERS,
            "expert:NAME|PATH[?PLANNER_OPTION=VALUE&...]",
            "meta:NAME|PATH[?ADAPTER_OR_PLANNER_OPTION=VALUE&...]",
        ]
    )


def make_controller(spec: str, *, device: str = "cpu") -> System:
    """Builds the controller `spec` names, e.g. "stand", "random" or "expert:default"."""
    from drake_metaloco.blocks.controllers.simple import RandomController, StandController

    if spec == "stand":
        return StandController()
    if spec == "random":
        return RandomController(constrained=True)
    if spec == "random_unconstrained":
        return RandomController(constrained=False)
    if spec.startswith("expert:"):
        return _make_expert(spec.removeprefix("expert:"), device=device)
    if spec.startswith("meta:"):
        return _make_meta(spec.removeprefix("meta:"), device=device)
    raise ControllerError(f"unknown controller {spec!r}; valid controllers: {controller_choices()}")


def _make_expert(spec: str, *, device: str) -> System:
    """`NAME|PATH`, optionally `?option=value&...` over its planner: `planner` and the
    planner's options, e.g. `expert:default?planner=icem&population=200&horizon=20`."""
    from drake_metaloco.blocks.controllers.mpc import (
        EXPERT_MODEL_FILE,
        MpcController,
        load_expert,
        resolve_expert,
        shipped_experts,
    )

    name_or_path, _, query = spec.partition("?")
    planner_overrides, rest = _split_query(query, PLANNER_KEYS)
    if rest:
        raise ControllerError(
            f"bad expert option {rest[0]!r}; options are KEY=VALUE with KEY one of "
            f"{', '.join(PLANNER_KEYS)}"
        )

    def build(directory):
        model, config = load_expert(directory, device=device)
        config = with_planner_overrides(config, planner_overrides)
        return MpcController(model, config, device=device)

    return _load_learned(
        name_or_path, "expert", EXPERT_MODEL_FILE, resolve_expert, shipped_experts, build
    )


def _planner_option_defaults(planner_class) -> dict:
    """The options a planner class takes (its and its bases' keyword arguments) and their
    defaults."""
    import inspect

    defaults = {}
    for klass in reversed(planner_class.__mro__):
        if "__init__" in vars(klass):
            defaults |= {
                name: parameter.default
                for name, parameter in inspect.signature(klass.__init__).parameters.items()
                if parameter.default is not parameter.empty
            }
    for internal in ("device", "generator", "seed", "initial_std"):
        defaults.pop(internal, None)
    return defaults


def _planner_keys() -> tuple[str, ...]:
    from drake_metaloco.learning.planning import PLANNERS

    names = {"planner"}
    for planner_class in PLANNERS.values():
        names |= set(_planner_option_defaults(planner_class))
    return tuple(sorted(names))


#: What `?KEY=VALUE` may set on a learned controller's planner.
PLANNER_KEYS = _planner_keys()


def _split_query(query: str, keys: tuple[str, ...]) -> tuple[dict, list[str]]:
    """The `KEY=VALUE` items of `query` whose KEY is one of `keys` (values read as JSON,
    else text), and the other items."""
    import json

    chosen, rest = {}, []
    for item in filter(None, query.split("&")):
        key, equals, text = item.partition("=")
        if key not in keys or not equals:
            rest.append(item)
            continue
        try:
            chosen[key] = json.loads(text)
        except ValueError:
            chosen[key] = text
    return chosen, rest


_TYPE_NAMES = {int: "an integer", float: "a finite number", bool: "true or false", str: "a text"}


def _typed(what: str, key: str, value, default):
    """`value` as the type of the option's `default` (an int where a float is wanted is
    taken; None: an optional number), else a ControllerError naming the option. NaN and
    infinity are refused: every comparison a planner checks its options with is false."""
    import math

    if default is None:
        expected = type(value) if type(value) in (int, float) else float
    else:
        expected = type(default)
    if expected is float and type(value) is int:
        value = float(value)
    if type(value) is not expected or (expected is float and not math.isfinite(value)):
        name = _TYPE_NAMES.get(expected, f"a {expected.__name__}")
        raise ControllerError(f"{what} {key} needs {name}, got {value!r}")
    return value


def with_planner_overrides(config: MpcConfig, overrides: dict) -> MpcConfig:
    """`config` with `planner` and planner options replaced; another planner than the
    configured one starts from its own defaults."""
    import dataclasses

    from drake_metaloco.learning.planning import PLANNERS

    if not overrides:
        return config
    overrides = dict(overrides)
    planner = overrides.pop("planner", config.planner)
    if planner not in PLANNERS:
        raise ControllerError(f"unknown planner {planner!r}; valid planners: {', '.join(PLANNERS)}")
    options = dict(config.planner_options) if planner == config.planner else {}
    defaults = _planner_option_defaults(PLANNERS[planner])
    for key, value in overrides.items():
        if key not in defaults:
            raise ControllerError(
                f"planner {planner!r} has no option {key!r}; its options: "
                f"{', '.join(sorted(defaults))}"
            )
        overrides[key] = _typed("planner option", key, value, defaults[key])
    return dataclasses.replace(config, planner=planner, planner_options=options | overrides)


def checked_planner_options(config: MpcConfig) -> MpcConfig:
    """`config` with its planner and options checked as a `?KEY=VALUE` is: what a model
    folder's settings file says is held to what a command line may say."""
    import dataclasses

    options = {"planner": config.planner, **config.planner_options}
    return with_planner_overrides(dataclasses.replace(config, planner_options={}), options)


def _make_meta(spec: str, *, device: str) -> System:
    """`NAME|PATH`, optionally `?option=value&...` over the adapter's settings or the
    planner's (as for an expert; a name both have is the adapter's), e.g.
    `meta:four_conditions?inner_steps=0&choose_condition=false` (adaptation off)."""
    import dataclasses

    from drake_metaloco.blocks.controllers.meta_adapter import (
        META_MODEL_FILE,
        load_meta_controller,
        resolve_meta_model,
        shipped_meta_models,
    )
    from drake_metaloco.learning.meta.adaptation import AdaptationConfig

    name_or_path, _, query = spec.partition("?")
    adapter_keys = tuple(field.name for field in dataclasses.fields(AdaptationConfig))
    adapter_values, rest = _split_query(query, adapter_keys)  # a name both have: the adapter's
    planner_overrides, rest = _split_query("&".join(rest), PLANNER_KEYS)
    if rest:
        raise ControllerError(
            f"bad meta controller option {rest[0]!r}; options are KEY=VALUE with KEY one of "
            f"{', '.join(adapter_keys)} (the adapter's) or {', '.join(PLANNER_KEYS)} (the "
            "planner's)"
        )
    defaults = AdaptationConfig()
    overrides = {
        key: _typed("meta controller option", key, value, getattr(defaults, key))
        for key, value in adapter_values.items()
    }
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
