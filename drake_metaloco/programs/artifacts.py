"""What every program writes the same way: atomic files, JSON, safe file names, the git
commit, portable paths."""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import json
import math
import os
import shutil
import signal
import stat
import subprocess
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import torch

from drake_metaloco.programs.cli import (  # noqa: F401 (the programs' import)
    INTERRUPTED_EXIT_CODE,
    interrupted,
    note_written,
    written_line,
    written_mark,
    written_since,
)
from drake_metaloco.programs.output_paths import OutputError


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


#: The files that make a folder a finished artifact: a model, or a study's results.
#: (Literal names: the modules that define them import this one.)
FINISHED_MODEL_FILES = ("expert.json", "meta.json")
FINISHED_STUDY_FILES = ("summary.json", "study.json", "report.md")


def check_output_folder(out: Path) -> None:
    """Raises OutputError where `out` cannot be a folder: it, or a folder above it, is a file."""
    for folder in (out, *out.parents):
        if folder.exists() or folder.is_symlink():
            if not folder.is_dir():
                where = "--out" if folder == out else f"--out {out}: its folder"
                raise OutputError(f"{where} {folder} is a file, not a folder")
            return


def refuse_finished(out: Path, *, instead: str, files: tuple[str, ...] | None = None) -> None:
    """Raises OutputError if `out` holds a finished model or study (one of `files`, all by
    default): what the project ships is never rewritten by a program that does not
    continue it. `instead` says what to do."""
    for name in files or (*FINISHED_MODEL_FILES, *FINISHED_STUDY_FILES):
        if (out / name).is_file():
            what = "a finished model" if name in FINISHED_MODEL_FILES else "a finished study"
            raise OutputError(f"{out} holds {what} ({name}), left as it is: {instead}")


LOCK_FILE = ".writer.lock"


@contextlib.contextmanager
def output_lock(out: Path) -> Iterator[None]:
    """Holds `out` (made if missing) for this process alone: a second writer is refused
    with the holder's pid. A POSIX record lock: the kernel drops it when the holder dies,
    kill -9 included, and forked workers do not inherit it. A folder made here and left
    empty (a refused run) is removed again."""
    check_output_folder(out)
    made = not out.exists()
    path = out / LOCK_FILE
    while True:
        try:
            out.mkdir(parents=True, exist_ok=True)
            descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as error:  # read-only, not ours, a full disk
            raise OutputError(
                f"cannot write --out {out}: {error.strerror or error}; choose a folder this "
                "user can write"
            ) from None
        try:
            fcntl.lockf(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(descriptor, 32).decode(errors="replace").strip() or "unknown"
            os.close(descriptor)
            raise OutputError(
                f"{out} is being written by process {holder}; wait for it to end, or choose "
                "another --out"
            ) from None
        # A holder that just ended removed the file we opened: lock the one now there.
        with contextlib.suppress(FileNotFoundError):
            if os.path.samestat(os.fstat(descriptor), os.stat(path)):
                break
        os.close(descriptor)
    os.ftruncate(descriptor, 0)
    os.write(descriptor, f"{os.getpid()}\n".encode())
    try:
        yield
    finally:
        path.unlink(missing_ok=True)  # before the unlock: a waiter then retries the new file
        os.close(descriptor)
        if made:
            with contextlib.suppress(OSError):
                out.rmdir()  # only if empty


def _special_file(path: Path) -> bool:
    """Whether `path` is a device, FIFO or socket (written to as it is, never replaced)."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def is_regular_or_new(path: Path) -> bool:
    """Whether a file written at `path` is a file of its own: none there yet, or a regular one
    (a name no file can have, too long, is none: its write is refused by name)."""
    try:
        return not path.exists() or path.is_file()
    except OSError:
        return True


def check_output_file(path: Path, flag: str) -> None:
    """Raises OutputError unless a file can be written at `path` (its folder is made):
    checked before a program's work, so a long run never ends in an unwritable path."""
    try:
        if path.is_dir():
            raise OSError("it is a directory")
        for folder in path.parents:
            if folder.exists():
                if not folder.is_dir():
                    raise OSError(f"{folder} is a file, not a folder")
                break
        if _special_file(path):
            if not os.access(path, os.W_OK):
                raise OSError("it is not writable")
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.probe."):
            pass
        if path.exists() and not os.access(path, os.W_OK):
            raise OSError("it is not writable")
    except OSError as error:
        raise OutputError(f"cannot write {flag} {path}: {error.strerror or error}") from None


def atomic_write_text(path: Path, text: str) -> None:
    """Writes the whole file or nothing: a temporary file beside `path` (its folder made),
    renamed into place; readable by all, as a replay or a report is for sharing. A device
    or FIFO (/dev/stdout, /dev/null) is written to directly: a rename would replace it.
    Any failure is an OutputError naming the file."""
    if _special_file(path):
        try:
            with open(path, "w") as file:
                file.write(text)
        except OSError as error:
            raise OutputError(f"cannot write {path}: {error.strerror or error}") from None
        note_written(path)
        return
    atomic_write_file(path, lambda temporary: temporary.write_text(text))


def atomic_write_file(path: Path, write: Callable[[Path], Any]) -> None:
    """`write(temporary)` to a temporary file beside `path`, then renamed into place. A
    directory or a device at `path` is refused (binary artifacts belong in a folder); any
    failure is an OutputError naming the file."""
    try:
        if path.is_dir() or _special_file(path):
            raise OSError(f"{path} is not a regular file")
        path.parent.mkdir(parents=True, exist_ok=True)
        # The name keeps the suffix: np.savez appends .npz to a name without it.
        handle, name = tempfile.mkstemp(
            dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix
        )
        os.close(handle)
        temporary = Path(name)
        try:
            write(temporary)
            os.chmod(temporary, 0o644)  # mkstemp makes it private
            with deferred_interrupts():  # what an interrupt's line says was written, was
                os.replace(temporary, path)
                note_written(path)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
    except OSError as error:
        raise OutputError(f"cannot write {path}: {error.strerror or error}") from None
    except RuntimeError as error:  # torch's writer: a full disk is "unexpected pos ..."
        raise OutputError(f"cannot write {path}: {_write_failure(path, error)}") from None


def _write_failure(path: Path, error: RuntimeError) -> str:
    """Why a writer that raises no OSError failed: a full disk by name, else its message."""
    with contextlib.suppress(OSError):
        if shutil.disk_usage(path.parent).free < 1 << 20:
            return "No space left on device"
    return " ".join(str(error).split())


def atomic_torch_save(value: Any, path: Path) -> None:
    """`torch.save` to a temporary file beside `path`, then renamed into place."""
    atomic_write_file(path, lambda temporary: torch.save(value, temporary))


def atomic_write_csv(path: Path, rows: Iterable[dict[str, Any]], columns: Sequence[str]) -> None:
    """Writes a CSV of a header of `columns` and these rows (a missing field empty) whole
    or not at all, as `atomic_write_text` does."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, restval="")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def json_text(value: Any) -> str:
    """`value` as the programs write JSON: indented, ending in a newline, a non-finite
    float as null (JSON has no NaN or infinity) and every key a string."""
    return json.dumps(_json_safe(value), indent=2) + "\n"


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(key): _json_safe(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(item) for item in value]
    return value


def safe_file_name(name: str) -> str:
    """`name` with every character but letters, digits, "-", "_" and "." made "_": a name
    that is one file on any system (no folders, no shell characters)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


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


def atomic_save_figure(figure: Any, path: Path, dpi: int = 110) -> None:
    """Writes a matplotlib `figure` to `path` whole or not at all, then closes it."""
    import matplotlib.pyplot as plt

    try:
        atomic_write_file(path, lambda temporary: figure.savefig(temporary, dpi=dpi))
    finally:
        plt.close(figure)
