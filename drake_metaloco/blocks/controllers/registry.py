"""Where learned controllers live: shipped under models/learned/<kind>/<name>, or any path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from drake_metaloco import robot
from drake_metaloco.learning.settings import read_text_file
from drake_metaloco.robots import DEFAULT_ROBOT, RobotDescription


def learned_root(kind: str) -> Path:
    """models/learned/experts or models/learned/meta, installed or not."""
    return robot.models_directory() / "learned" / kind


def resolve_learned(spec: str, kind: str, marker_file: str) -> Path:
    """The directory `spec` names: a path holding `marker_file`, or a shipped name."""
    candidate = Path(spec)
    if _is_file(candidate):
        candidate = candidate.parent
    if _is_file(candidate / marker_file):
        return candidate
    shipped = learned_root(kind) / spec
    if _is_file(shipped / marker_file):
        return shipped
    raise FileNotFoundError(spec)


def _is_file(path: Path) -> bool:
    """Whether `path` is a file; False for a name no file can have (too long, a NUL)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def shipped_learned(kind: str, marker_file: str) -> list[str]:
    return sorted(p.name for p in learned_root(kind).glob("*") if (p / marker_file).is_file())


def model_robot(
    values: dict[str, Any], path: Path, expected: RobotDescription | None = None
) -> str:
    """The robot a model folder's settings are for (their `robot` field; without one, the
    SpotMicro, which every model was trained on before there was a second robot); a
    ValueError where it is not `expected`."""
    name = values.get("robot", DEFAULT_ROBOT)
    if expected is not None and name != expected.name:
        raise ValueError(
            f"{path} is a model of the {name} robot; this scenario's robot is the "
            f"{expected.name} (its default controller: {expected.default_controller})"
        )
    return name


def read_model_settings(path: Path, required: tuple[str, ...]) -> dict[str, Any]:
    """The mapping a model folder's settings file (expert.json, meta.json) holds, with
    its `required` fields. A missing file is an error, not the defaults: they are another
    planner than the model was trained with (a ValueError naming the file, as for any
    unreadable, non-JSON or incomplete one)."""
    if not path.exists():
        raise ValueError(f"{path} is missing (the model's planner and settings)")
    try:
        values = json.loads(read_text_file(path, str(path), "JSON"))
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not valid JSON: {error}") from None
    except RecursionError:  # JSON has no depth limit of its own
        raise ValueError(f"{path} nests its JSON too deep to be a model's settings") from None
    if not isinstance(values, dict):
        raise ValueError(f"{path} must hold a mapping, got {type(values).__name__}")
    missing = [name for name in required if name not in values]
    if missing:
        raise ValueError(f"{path} has no {', '.join(missing)} field")
    return values
