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
# runs (MPC step 15 -> 47 ms beside one busy process); one thread costs ~1.3x when idle.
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


def _make_meta(name_or_path: str, *, device: str) -> System:
    from drake_metaloco.controllers.meta_adapter import (
        META_MODEL_FILE,
        load_meta_controller,
        resolve_meta_model,
        shipped_meta_models,
    )

    return _load_learned(
        name_or_path,
        "meta-trained model",
        META_MODEL_FILE,
        resolve_meta_model,
        shipped_meta_models,
        lambda directory: load_meta_controller(directory, device=device),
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
    except ValueError as error:
        raise ControllerError(f"cannot load {what} {name_or_path!r}: {error}") from None
