"""The 50 Hz controllers, chosen by name.

Every controller is a System with input ports `observation` and
`commanded_forward_velocity` and an output port `desired_joint_positions`.
"""

from __future__ import annotations

from pydrake.systems.framework import System

SIMPLE_CONTROLLERS = ("stand", "random", "random_unconstrained")
LEARNED_PREFIXES = ("expert:",)
DEFAULT_CONTROLLER = "stand"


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
    raise ControllerError(f"unknown controller {spec!r}; valid controllers: {controller_choices()}")
