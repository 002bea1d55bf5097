"""What every program writes the same way: atomic files, the git commit, portable paths."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch

#: The exit code of a program stopped by Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED_EXIT_CODE = 130


def interrupted(what_remains: str) -> int:
    """One line on stderr saying what an interrupted program leaves; its exit code."""
    print(f"interrupted: {what_remains}", file=sys.stderr)
    return INTERRUPTED_EXIT_CODE


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Holds Ctrl-C until the block is done: files written together (a checkpoint's
    dataset, state and log) are then never left half-updated by an interrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def atomic_write_text(path: Path, text: str) -> None:
    """Writes the whole file or nothing: a temporary file beside `path` (its folder made),
    renamed into place; readable by all, as a replay or a report is for sharing."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "w") as file:
            file.write(text)
        os.chmod(temporary, 0o644)  # mkstemp makes it private
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def atomic_torch_save(value: Any, path: Path) -> None:
    """`torch.save` to a temporary file beside `path`, then renamed into place."""
    temporary = path.with_name(path.name + ".tmp")
    torch.save(value, temporary)
    os.replace(temporary, path)


def git_commit() -> str:
    """The commit of the code that runs ("unknown" outside a git checkout)."""
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def portable_path(path: str | os.PathLike) -> str:
    """A path relative to the working directory where it lies below it (no machine paths)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)
