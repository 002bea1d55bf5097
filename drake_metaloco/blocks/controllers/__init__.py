"""The 50 Hz controllers, chosen by name.

Every controller is a System with input ports `observation` and
`commanded_forward_velocity` and an output port `desired_joint_positions`.
"""

from __future__ import annotations

from pydrake.systems.framework import System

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
        [*SIMPLE_CONTROLLERS, "expert:NAME|PATH", "meta:NAME|PATH[?ADAPTER_OPTION=VALUE&...]"]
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


def _make_expert(name_or_path: str, *, device: str) -> System:
    from drake_metaloco.blocks.controllers.mpc import (
        EXPERT_MODEL_FILE,
        MpcController,
        load_expert,
        resolve_expert,
        shipped_experts,
    )

    def build(directory):
        model, config = load_expert(directory, device=device)
        return MpcController(model, config, device=device)

    return _load_learned(
        name_or_path, "expert", EXPERT_MODEL_FILE, resolve_expert, shipped_experts, build
    )


def _make_meta(spec: str, *, device: str) -> System:
    """`NAME|PATH`, optionally `?option=value&...` over the adapter's settings, e.g.
    `meta:four_conditions?inner_steps=0&choose_condition=false` (adaptation off)."""
    from drake_metaloco.blocks.controllers.meta_adapter import (
        META_MODEL_FILE,
        load_meta_controller,
        resolve_meta_model,
        shipped_meta_models,
    )

    name_or_path, _, query = spec.partition("?")
    overrides = _adapter_overrides(query)
    return _load_learned(
        name_or_path,
        "meta-trained model",
        META_MODEL_FILE,
        resolve_meta_model,
        shipped_meta_models,
        lambda directory: load_meta_controller(
            directory, device=device, adaptation_overrides=overrides
        ),
    )


def _adapter_overrides(query: str) -> dict:
    import dataclasses
    import json

    from drake_metaloco.learning.meta.adaptation import AdaptationConfig

    valid = [field.name for field in dataclasses.fields(AdaptationConfig)]
    overrides = {}
    for item in filter(None, query.split("&")):
        key, equals, text = item.partition("=")
        if key not in valid or not equals:
            raise ControllerError(
                f"bad meta controller option {item!r}; options are KEY=VALUE with KEY one of "
                f"{', '.join(valid)}"
            )
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        default = getattr(AdaptationConfig(), key)
        if default is None:  # an optional number: a rate (float) or a window (int)
            expected = type(value) if type(value) in (int, float) else float
        else:
            expected = type(default)
        if expected is float and type(value) is int:
            value = float(value)
        if type(value) is not expected:
            raise ControllerError(
                f"meta controller option {key} needs a {expected.__name__}, got {text!r}"
            )
        overrides[key] = value
    return overrides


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
    except ValueError as error:
        raise ControllerError(f"cannot load {what} {name_or_path!r}: {error}") from None
