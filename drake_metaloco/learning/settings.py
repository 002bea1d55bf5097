"""Settings as dataclasses: unknown keys refused with the valid ones listed, each value
checked against its field's annotation, ranges named; the one check recipes, model folders'
settings and the MPC's configuration go through. Plain Python: the learning package
uses it, and it knows nothing of the programs."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any


class RecipeError(ValueError):
    """A recipe file or override that cannot be read, or names an unknown setting."""


def check_fields(schema: type, values: dict[str, Any], where: str = "recipe") -> None:
    """Raises RecipeError for keys that are not init fields of the dataclass `schema`."""
    if not isinstance(values, dict):
        raise RecipeError(f"{where} must be a mapping, got {values!r}")
    valid = [field.name for field in dataclasses.fields(schema) if field.init]
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise RecipeError(
            f"unknown {where} setting(s) {', '.join(unknown)}; valid: {', '.join(valid)}"
        )


def check_types(schema: type, values: dict[str, Any], where: str = "recipe") -> None:
    """Raises RecipeError naming the first value whose type is not its field's annotation
    (an integer, a finite number, true/false, a name, a list, a mapping, or null where
    the field allows it): before the schema compares or computes with it."""
    try:
        hints = typing.get_type_hints(schema)
    except (NameError, TypeError):  # an annotation only a type checker resolves
        return
    for name, value in values.items():
        hint = hints.get(name)
        if hint is not None and not _fits(value, hint):
            field = name if where == "recipe" else f"{where}.{name}"
            expected = " or ".join(_describe(option) for option in _options(hint))
            raise RecipeError(f"{field} must be {expected}, got {value!r}{_as_text(value)}")


def _as_text(value: Any) -> str:
    """A hint where YAML read a number as text."""
    if not isinstance(value, str):
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    return " (YAML reads 1e-3 as text: write 1.0e-3 or 1.0e+3)"


def _options(hint: Any) -> tuple[Any, ...]:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def _fits(value: Any, hint: Any) -> bool:
    """Whether `value` is of the annotation `hint` (types this module cannot tell pass)."""
    if len(_options(hint)) > 1:
        return any(_fits(value, option) for option in _options(hint))
    origin, arguments = typing.get_origin(hint), typing.get_args(hint)
    if hint is type(None):
        return value is None
    if origin is typing.Literal:
        return value in arguments and type(value) in {type(choice) for choice in arguments}
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        number = isinstance(value, int | float) and not isinstance(value, bool)
        return number and math.isfinite(value)
    if hint is str:
        return isinstance(value, str)
    if hint is list or origin in (list, tuple):
        if not isinstance(value, list | tuple):
            return False
        return not arguments or all(_fits(entry, arguments[0]) for entry in value)
    if hint is dict or origin is dict:
        return isinstance(value, dict)
    return True


def _describe(hint: Any) -> str:
    origin = typing.get_origin(hint)
    names = {int: "an integer", float: "a finite number", bool: "true or false", str: "a name"}
    if hint is type(None):
        return "null"
    if origin is typing.Literal:
        return "one of " + ", ".join(map(str, typing.get_args(hint)))
    if hint in names:
        return names[hint]
    if hint is list or origin in (list, tuple):
        items = {str: " of names", int: " of integers", float: " of numbers"}
        return "a list" + items.get((typing.get_args(hint) or (None,))[0], "")
    if hint is dict or origin is dict:
        return "a mapping"
    return getattr(hint, "__name__", str(hint))


def check_range(
    value: float, name: str, low: float, high: float, *, above_low: bool = False
) -> None:
    """Raises RecipeError unless low <= value <= high (low < value with `above_low`)."""
    if not (low < value if above_low else low <= value) or not value <= high:
        bounds = f"{'(' if above_low else '['}{low:g}, {high:g}]"
        raise RecipeError(f"{name} must be in {bounds}, got {value}")


def build(schema: type, values: dict[str, Any], where: str = "recipe") -> Any:
    """`schema(**values)` after `check_fields` and `check_types`, its own validation
    errors as RecipeError."""
    check_fields(schema, values, where)
    check_types(schema, values, where)
    try:
        return schema(**values)
    except (TypeError, ValueError) as error:
        raise RecipeError(f"{where}: {error}") from None
