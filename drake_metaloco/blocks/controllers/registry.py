"""Where learned controllers live: shipped under models/learned/<kind>/<name>, or any path."""

from __future__ import annotations

from pathlib import Path

from drake_metaloco import robot


def learned_root(kind: str) -> Path:
    """models/learned/experts or models/learned/meta, installed or not."""
    return robot.models_directory() / "learned" / kind


def resolve_learned(spec: str, kind: str, marker_file: str) -> Path:
    """The directory `spec` names: a path holding `marker_file`, or a shipped name."""
    candidate = Path(spec)
    if candidate.is_file():
        candidate = candidate.parent
    if (candidate / marker_file).is_file():
        return candidate
    shipped = learned_root(kind) / spec
    if (shipped / marker_file).is_file():
        return shipped
    raise FileNotFoundError(spec)


def shipped_learned(kind: str, marker_file: str) -> list[str]:
    return sorted(p.name for p in learned_root(kind).glob("*") if (p / marker_file).is_file())
