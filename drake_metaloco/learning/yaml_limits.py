"""Bounds on YAML that comes from outside (a scenario file or text, a recipe, a `--set`
value): its length, its nesting and its size once aliases are expanded, checked on the
parser's events before anything builds, expands or type-checks it. A "billion laughs"
alias bomb or 20 000 nested brackets is refused in milliseconds, by the limit's name.

Plain Python and PyYAML (its C parser where installed); no Drake, no torch.
"""

from __future__ import annotations

import os

import yaml

#: Characters of YAML one file, scenario text or value may hold: the shipped scenario
#: file is 6 kB and the longest recipe 2 kB.
MAX_YAML_CHARS = 1_000_000
#: Mappings and lists inside one another: a scenario nests 4 deep, a recipe 3.
MAX_YAML_DEPTH = 32
#: Values (scalars, mappings and lists) once every alias is expanded: a scenario of a
#: thousand pushes is 12 000.
MAX_YAML_NODES = 100_000

_PARSER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the same events, faster
_OPENS = (yaml.MappingStartEvent, yaml.SequenceStartEvent)
_CLOSES = (yaml.MappingEndEvent, yaml.SequenceEndEvent)


class YamlLimitError(ValueError):
    """YAML beyond one of the limits above; the message names the source and the limit."""


def check_yaml_limits(text: str, source: str) -> None:
    """Raises YamlLimitError naming `source` (e.g. "--scenario-text") where `text` is
    longer than MAX_YAML_CHARS, nests deeper than MAX_YAML_DEPTH or expands to more than
    MAX_YAML_NODES values. Malformed YAML raises yaml.YAMLError, as parsing it would;
    the scan stops at the first limit passed, so it costs no more than reading the text."""
    if len(text) > MAX_YAML_CHARS:
        raise YamlLimitError(
            f"{source} is {len(text)} characters of YAML, over the size limit of {MAX_YAML_CHARS}"
        )
    try:
        _scan(text, source)
    except yaml.YAMLError as error:  # libyaml reads ahead, and stops at 1000 levels itself
        if "nesting depth" not in str(error):
            raise
        raise YamlLimitError(_too_deep(source)) from None


def _too_deep(source: str) -> str:
    return (
        f"{source} nests mappings and lists more than {MAX_YAML_DEPTH} deep (the YAML "
        "nesting limit)"
    )


def _scan(text: str, source: str) -> None:
    expanded: dict[str, int] = {}  # an anchor's values, aliases within it expanded
    starts: list[tuple[str | None, int]] = []  # each open collection's anchor, first node
    nodes = 0
    for event in yaml.parse(text, Loader=_PARSER):
        if isinstance(event, _OPENS):
            if len(starts) == MAX_YAML_DEPTH:
                raise YamlLimitError(_too_deep(source))
            starts.append((event.anchor, nodes))
            nodes += 1
        elif isinstance(event, _CLOSES):
            anchor, first = starts.pop()
            if anchor is not None:
                expanded[anchor] = nodes - first
        elif isinstance(event, yaml.ScalarEvent):
            nodes += 1
            if event.anchor is not None:
                expanded[event.anchor] = 1
        elif isinstance(event, yaml.AliasEvent):
            nodes += expanded.get(event.anchor, 1)  # an unknown one: the parser refuses it
        if nodes > MAX_YAML_NODES:
            raise YamlLimitError(
                f"{source} expands to more than {MAX_YAML_NODES} YAML values, an alias "
                "counted as what it repeats (the YAML alias-expansion limit)"
            )


def read_limited_text(path: str | os.PathLike, label: str) -> str:
    """The text of the file `path`, of which at most MAX_YAML_CHARS + 1 characters are
    read: a YamlLimitError naming `label` for a longer one (OSError and
    UnicodeDecodeError as reading raises them)."""
    with open(path) as file:
        text = file.read(MAX_YAML_CHARS + 1)
    if len(text) > MAX_YAML_CHARS:
        raise YamlLimitError(f"{label} is over the size limit of {MAX_YAML_CHARS} characters")
    return text


def one_line(error: BaseException) -> str:
    """An error's message on one line (PyYAML's span three, with a caret)."""
    return " ".join(str(error).split())
