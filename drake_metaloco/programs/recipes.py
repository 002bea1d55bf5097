"""Typed recipes: a training program's settings as one YAML file plus `--set` overrides.

A recipe is a dataclass (the program's config); its YAML file holds any subset of the
fields, nested dataclasses as mappings, and unknown keys are refused with the valid
ones listed. `--set key=value` (dotted keys for nested fields, the value read as YAML)
goes over the file. The resolved recipe is what a model folder records, so re-running
it remakes the model.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from drake_metaloco.programs.cli import ProgramParser

RECIPE_FILE = "recipe.yaml"


class RecipeError(ValueError):
    """A recipe file or override that cannot be read, or names an unknown setting."""


def recipe_parser(module: str, doc: str, what: str, example: str) -> argparse.ArgumentParser:
    """The command line of the program `module` run by a recipe: --recipe, --set, --out."""
    parser = ProgramParser(
        module=module, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--recipe", type=Path, help=f"a {what} recipe (YAML; see recipes/)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"a recipe setting over the file, e.g. {example}",
    )
    parser.add_argument("--out", type=Path, required=True, help="the output directory")
    return parser


def read_recipe_file(path: Path | None) -> dict[str, Any]:
    """The mapping a recipe file holds ({} for no file)."""
    if path is None:
        return {}
    try:
        values = yaml.safe_load(Path(path).read_text())
    except OSError as error:
        raise RecipeError(f"cannot read recipe {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise RecipeError(f"recipe {path} is not a text file (YAML in UTF-8)") from None
    except yaml.YAMLError as error:
        raise RecipeError(f"recipe {path} is not valid YAML: {error}") from None
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise RecipeError(
            f"recipe {path} must be a mapping of settings, got {type(values).__name__}"
        )
    return values


def apply_overrides(values: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """`values` with each `key.sub=value` override set (the value parsed as YAML)."""
    result = _plain(values)
    for item in overrides:
        key, equals, text = item.partition("=")
        if not equals or not key:
            raise RecipeError(f"--set needs KEY=VALUE, got {item!r}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise RecipeError(f"--set {key}: not a YAML value: {error}") from None
        *parents, leaf = key.split(".")
        target = result
        for parent in parents:
            child = target.setdefault(parent, {})
            if not isinstance(child, dict):
                raise RecipeError(f"--set {key}: {parent} is not a group of settings")
            target = child
        target[leaf] = value
    return result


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


class _RecipeDumper(yaml.SafeDumper):
    """Mappings as blocks, lists (joint angles, expert names) on one line."""


_RecipeDumper.add_representer(
    list,
    lambda dumper, data: dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True),
)


def recipe_text(values: dict[str, Any]) -> str:
    """The YAML of a resolved recipe, in field order."""
    return yaml.dump(
        _plain(values), Dumper=_RecipeDumper, sort_keys=False, default_flow_style=False, width=100
    )


def _plain(values: Any) -> Any:
    """A copy, tuples as lists (so that the YAML has no Python tags)."""
    if isinstance(values, dict):
        return {key: _plain(value) for key, value in values.items()}
    if isinstance(values, list | tuple):
        return [_plain(value) for value in values]
    return values
