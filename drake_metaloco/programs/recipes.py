"""Typed recipes: a training program's settings as one YAML file plus `--set` overrides.

A recipe is a dataclass (the program's config); its YAML file holds any subset of the
fields, nested dataclasses as mappings, and unknown keys are refused with the valid
ones listed. `--set key=value` (dotted keys for nested fields, the value read as YAML)
goes over the file. The resolved recipe is what a model folder records, so re-running
it remakes the model.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from drake_metaloco.blocks.controllers import DEFAULT_TORCH_THREADS
from drake_metaloco.learning.settings import (  # noqa: F401 (the programs' one check)
    RecipeError,
    build,
    check_fields,
    check_range,
    check_types,
    read_text_file,
)
from drake_metaloco.learning.yaml_limits import YamlLimitError, check_yaml_limits, one_line
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import output_path

RECIPE_FILE = "recipe.yaml"


def recipe_parser(module: str, doc: str, what: str, example: str) -> argparse.ArgumentParser:
    """The command line of the program `module` run by a recipe: --recipe, --set, --out
    and --threads."""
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
    parser.add_argument("--out", type=output_path, required=True, help="the output directory")
    parser.add_argument(
        "--threads",
        type=int,
        default=DEFAULT_TORCH_THREADS,
        help=f"torch threads (default {DEFAULT_TORCH_THREADS}, the threading rule)",
    )
    return parser


def read_recipe_file(path: Path | None) -> dict[str, Any]:
    """The mapping a recipe file holds ({} for no file)."""
    if path is None:
        return {}
    text = read_text_file(path, f"recipe {path}", "YAML", RecipeError)
    values = _bounded_yaml(text, f"recipe {path}", f"recipe {path} is not valid YAML")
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
        value = _bounded_yaml(text, f"--set {key}", f"--set {key}: not a YAML value")
        *parents, leaf = key.split(".")
        target = result
        for parent in parents:
            child = target.setdefault(parent, {})
            if not isinstance(child, dict):
                raise RecipeError(f"--set {key}: {parent} is not a group of settings")
            target = child
        target[leaf] = value
    return result


def _bounded_yaml(text: str, source: str, malformed: str) -> Any:
    """`text` read as YAML once its size, nesting and aliases are in bounds
    (`yaml_limits`); a RecipeError of one line naming `source` else, or starting with
    `malformed` for malformed YAML."""
    try:
        check_yaml_limits(text, source)
        return yaml.safe_load(text)
    except YamlLimitError as error:
        raise RecipeError(str(error)) from None
    except yaml.YAMLError as error:
        raise RecipeError(f"{malformed}: {one_line(error)}") from None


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
