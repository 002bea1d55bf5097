"""`episodes.csv`: a study's episodes on disk, one row each, and reading them back."""

from __future__ import annotations

import contextlib
import csv
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from drake_metaloco.programs.artifacts import atomic_write_csv, deferred_interrupts, note_written

_TEXT_COLUMNS = ("row", "column", "controller", "scenario", "scenario_text", "key")

#: Columns that measure this machine's speed, not the episode: they differ run to run.
TIMING_COLUMNS = frozenset(
    {"wall_time_s", "realtime_factor", "mpc_step_ms_median", "adapter_step_ms_median"}
)


class EpisodeTable:
    """episodes.csv: appended row by row, so an interrupted study loses nothing."""

    def __init__(self, path: Path) -> None:
        self.path = path
        # As written, so that rewriting the file (for a new column) changes no value's text.
        self._text_rows: list[dict[str, str]] = []
        self._columns: list[str] | None = None
        torn = False
        if path.is_file():
            text = path.read_text()
            if text and not text.endswith("\n"):  # a row cut short by a kill: drop it
                text, torn = text[: text.rfind("\n") + 1], True
            reader = csv.DictReader(text.splitlines(keepends=True))
            self._text_rows = list(reader)
            self._columns = list(reader.fieldnames) if reader.fieldnames else None
        self.rows: list[dict[str, Any]] = [parse_row(row) for row in self._text_rows]
        if torn and self._columns is not None:
            self._rewrite(self._text_rows)  # its episode runs again

    @property
    def done_keys(self) -> set[str]:
        return {row["key"] for row in self.rows}

    def append(self, row: dict[str, Any]) -> None:
        text_row = {k: str(v) if v is not None else "" for k, v in row.items()}
        new_columns = [key for key in row if key not in (self._columns or [])]
        if self._columns is None or new_columns:
            # A column first seen now (e.g. velocity_rmse_mps): rewrite with the union.
            self._columns = [*(self._columns or []), *new_columns]
            self._rewrite(self._text_rows)
        with deferred_interrupts(), self.path.open("a", newline="") as file:
            csv.DictWriter(file, fieldnames=self._columns, restval="").writerow(text_row)
            note_written(self.path)
        self._text_rows.append(text_row)
        self.rows.append(parse_row(text_row))

    def remove(self, keys: set[str]) -> int:
        """Forgets the episodes with these keys (rewritten atomically); returns how many."""
        kept = [row for row in self._text_rows if row["key"] not in keys]
        removed = len(self._text_rows) - len(kept)
        if removed:
            self._rewrite(kept)
            self._text_rows = kept
            self.rows = [parse_row(row) for row in kept]
        return removed

    def _rewrite(self, text_rows: list[dict[str, str]]) -> None:
        """Replaces the file, atomically, by the header and these rows."""
        atomic_write_csv(self.path, text_rows, self._columns or [])


class StudyInterrupted(KeyboardInterrupt):
    """A Ctrl-C during a study in `out` (`interrupted_study_line` says what it leaves)."""

    def __init__(self, out: Path) -> None:
        super().__init__()
        self.out = out


@contextlib.contextmanager
def study_interrupts(out: Path) -> Iterator[None]:
    """A Ctrl-C in the block is a StudyInterrupted of `out`."""
    try:
        yield
    except StudyInterrupted:
        raise
    except KeyboardInterrupt:
        raise StudyInterrupted(out) from None


def interrupted_study_line(interrupt: KeyboardInterrupt) -> str:
    """What an interrupted study leaves: how many whole episode rows its episodes.csv holds."""
    out = getattr(interrupt, "out", None)
    if out is None:
        return "no episode ran; the same command runs the study"
    path = out / "episodes.csv"
    text = path.read_text() if path.is_file() else ""
    done = len(list(csv.DictReader(text[: text.rfind("\n") + 1].splitlines(keepends=True))))
    if not done:
        return f"no episode finished in {out}; the same command starts the study"
    return f"{path} holds {done} finished episode(s); the same command runs the rest"


def episode_outcomes(path: Path) -> dict[str, dict[str, Any]]:
    """An `episodes.csv`'s rows by key, parsed, without the timing columns: what must not
    depend on where or how the episodes ran (compared exactly: the floats are as written)."""
    with path.open(newline="") as file:
        return {
            row["key"]: {k: v for k, v in parse_row(row).items() if k not in TIMING_COLUMNS}
            for row in csv.DictReader(file)
        }


def parse_row(row: dict[str, str]) -> dict[str, Any]:
    """A row as read from the CSV, with its booleans, numbers and empty cells typed."""
    parsed: dict[str, Any] = {}
    for key, value in row.items():
        if value in ("True", "False"):
            parsed[key] = value == "True"
        elif value in ("", "None"):
            parsed[key] = None
        elif key in _TEXT_COLUMNS:
            parsed[key] = value
        else:
            try:
                parsed[key] = float(value) if key not in ("seed",) else int(float(value))
            except ValueError:
                parsed[key] = value
    return parsed
