"""The 50 Hz controllers, chosen by name.

Every controller is a System with input ports `observation` and
`commanded_forward_velocity` and an output port `desired_joint_positions`.
"""

from __future__ import annotations

from pydrake.systems.framework import System

SIMPLE_CONTROLLERS = ("stand", "random", "random_unconstrained")
LEARNED_PREFIXES = ("expert:", "meta:")
DEFAULT_CONTROLLER = "expert:default"


class ControllerError(ValueError):
    """An unknown controller or one whose files cannot be loaded."""


def controller_choices() -> str:
    return ", ".join([*SIMPLE_CONTROLLERS, *(f"{prefix}NAME|PATH" for prefix in LEARNED_PREFIXES)])


def make_controller(spec: str, *, device: str = "cpu") -> System:
    """Builds the controller `spec` names, e.g. "stand", "random" or "expert:default"."""
    from drake_metaloco.controllers.simple import RandomController, StandController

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
    from drake_metaloco.controllers.mpc import (
        MpcController,
        load_expert,
        resolve_expert,
        shipped_experts,
    )

    try:
        directory = resolve_expert(name_or_path)
    except FileNotFoundError:
        shipped = ", ".join(shipped_experts()) or "none shipped"
        raise ControllerError(
            f"no expert {name_or_path!r}: not a shipped expert ({shipped}) nor a directory "
            "holding model.pt"
        ) from None
    try:
        model, config = load_expert(directory, device=device)
    except ValueError as error:
        raise ControllerError(f"cannot load expert {name_or_path!r}: {error}") from None
    return MpcController(model, config, device=device)


def _make_meta(name_or_path: str, *, device: str) -> System:
    from drake_metaloco.controllers.meta_adapter import (
        load_meta_controller,
        resolve_meta_model,
        shipped_meta_models,
    )

    try:
        directory = resolve_meta_model(name_or_path)
    except FileNotFoundError:
        shipped = ", ".join(shipped_meta_models()) or "none shipped"
        raise ControllerError(
            f"no meta-trained model {name_or_path!r}: not a shipped one ({shipped}) nor a "
            "directory holding meta_model.pt"
        ) from None
    try:
        return load_meta_controller(directory, device=device)
    except ValueError as error:
        raise ControllerError(f"cannot load meta-trained model {name_or_path!r}: {error}") from None
