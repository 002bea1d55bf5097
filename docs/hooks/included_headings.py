"""A MkDocs hook: a report included into a page (`--8<-- "results/STUDY/report.md"`, as
pymdownx.snippets writes it) has its headings demoted below the section it sits in, so
a study's "# Study" title is not larger than the page's "## The shipped reports".

It inlines those lines itself (the same text snippets would include, its line range
"PATH:START:" or "PATH:START:END" too) before the Markdown is converted."""

from __future__ import annotations

import re
from pathlib import Path

_SNIPPET = re.compile(r'^--8<-- "([^":]+)(?::(\d*))?(?::(\d*))?"\s*$')
_HEADING = re.compile(r"^(#{1,6})(\s)")
_FENCE = re.compile(r"^\s*(```|~~~)")


def _headings(lines: list[str]) -> list[tuple[int, int]]:
    """(line index, level) of each Markdown heading outside code fences."""
    found, fenced = [], False
    for index, line in enumerate(lines):
        if _FENCE.match(line):
            fenced = not fenced
        elif not fenced and (heading := _HEADING.match(line)):
            found.append((index, len(heading[1])))
    return found


def _included(path: str, start: str | None, end: str | None, roots: list[Path]) -> list[str]:
    file = next((root / path for root in roots if (root / path).is_file()), None)
    if file is None:
        raise FileNotFoundError(f"included file not found: {path}")
    lines = file.read_text().splitlines()
    first = int(start) - 1 if start else 0
    return lines[first : int(end) if end else None]


def demote_included(markdown: str, roots: list[Path]) -> str:
    """`markdown` with each top-level snippet line replaced by its file's text, whose
    headings start one level below the section the line is in."""
    lines, out, level, fenced = markdown.splitlines(), [], 0, False
    for line in lines:
        if _FENCE.match(line):
            fenced = not fenced
        elif not fenced and (heading := _HEADING.match(line)):
            level = len(heading[1])
        elif not fenced and (snippet := _SNIPPET.match(line)):
            included = _included(*snippet.groups(), roots)
            levels = [depth for _, depth in _headings(included)]
            shift = max(level + 1 - min(levels), 0) if levels else 0
            for index, depth in _headings(included):
                included[index] = "#" * min(depth + shift, 6) + included[index][depth:]
            out += included
            continue
        out.append(line)
    return "\n".join(out) + ("\n" if markdown.endswith("\n") else "")


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ARG001 (MkDocs')
    root = Path(config["config_file_path"]).parent
    return demote_included(markdown, [root, Path(config["docs_dir"])])
