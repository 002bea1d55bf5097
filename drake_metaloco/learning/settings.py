"""Settings as dataclasses: unknown keys refused with the valid ones listed, each value
checked against its field's annotation, ranges named; the one check recipes, model folders'
settings and the MPC's configuration go through. Options given as `KEY=VALUE&...` (a
controller's name) are split and typed here too. Plain Python: the learning package
uses it, and it knows nothing of the programs."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from pathlib import Path
from typing import Any

from drake_metaloco.learning.yaml_limits import YamlLimitError, read_limited_text


class RecipeError(ValueError):
    """A recipe file or override that cannot be read, or names an unknown setting."""


def read_text_file(
    path: Path, label: str, text_format: str, error: type[ValueError] = ValueError
) -> str:
    """The text of the settings file `path`; one that cannot be read, is not UTF-8 text
    or is longer than MAX_YAML_CHARS (only that much is read) raises `error`, calling the
    file `label` and naming `text_format` (JSON, YAML)."""
    try:
        return read_limited_text(path, label)
    except YamlLimitError as problem:
        raise error(str(problem)) from None
    except OSError as problem:
        raise error(f"cannot read {label}: {problem.strerror or problem}") from None
    except UnicodeDecodeError:
        raise error(f"{label} is not a text file ({text_format} in UTF-8)") from None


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


_TYPE_NAMES = {int: "an integer", float: "a finite number", bool: "true or false", str: "a name"}


def _describe(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if hint is type(None):
        return "null"
    if origin is typing.Literal:
        return "one of " + ", ".join(map(str, typing.get_args(hint)))
    if hint in _TYPE_NAMES:
        return _TYPE_NAMES[hint]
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
        bounds = f"{'(' if above_low else '['}{_number(low)}, {_number(high)}]"
        raise RecipeError(f"{name} must be in {bounds}, got {value}")


def _number(value: float) -> str:
    """An integer bound as it is (1000000), a float in short (1e-06)."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def check_sizes(values: Any, ranges: dict[str, tuple[float, float]], where: str) -> None:
    """A RecipeError naming `where`.NAME and its range unless each size NAME in `ranges`
    that `values` (a mapping or a dataclass) sets to a number is in [low, high]: checked
    before anything of that size is allocated."""
    for name, (low, high) in ranges.items():
        value = values.get(name) if isinstance(values, dict) else getattr(values, name)
        if isinstance(value, int | float) and not isinstance(value, bool):
            check_range(value, f"{where}.{name}" if where != "recipe" else name, low, high)


def build(
    schema: type,
    values: dict[str, Any],
    where: str = "recipe",
    ranges: dict[str, tuple[float, float]] | None = None,
) -> Any:
    """`schema(**values)` after `check_fields`, `check_types` and `check_sizes` of
    `ranges`, its own validation errors as RecipeError."""
    check_fields(schema, values, where)
    check_types(schema, values, where)
    check_sizes(values, ranges or {}, where)
    try:
        return schema(**values)
    except (TypeError, ValueError) as error:
        raise RecipeError(f"{where}: {error}") from None


def split_options(text: str, names: tuple[str, ...]) -> tuple[dict[str, Any], list[str]]:
    """The `KEY=VALUE` items of `text` (`KEY=VALUE&...`) whose KEY is one of `names`, each
    value read as JSON (else kept as text), and the other items as they were."""
    chosen, rest = {}, []
    for item in filter(None, text.split("&")):
        key, equals, value = item.partition("=")
        if key not in names or not equals:
            rest.append(item)
            continue
        try:
            chosen[key] = json.loads(value)
        except ValueError:
            chosen[key] = value
    return chosen, rest


def typed_option(what: str, key: str, value: Any, default: Any) -> Any:
    """`value` as the type of the option's `default` (an integer where a float is wanted
    is taken; a None default: an optional number), else a RecipeError naming the option
    ("`what` `key` needs ..."). NaN and infinity are refused: every comparison an option
    is checked with is false for NaN."""
    if default is None:
        expected = type(value) if type(value) in (int, float) else float
    else:
        expected = type(default)
    if expected is float and type(value) is int:
        value = float(value)
    if type(value) is not expected or (expected is float and not math.isfinite(value)):
        name = _TYPE_NAMES.get(expected, f"a {expected.__name__}")
        raise RecipeError(f"{what} {key} needs {name}, got {value!r}")
    return value
