"""What every program's command line does the same way: a bad argument is one line and
exit 2; Ctrl-C is one line and exit 130, from the program's first line to its last; a
closed stdout (`| head -1`) ends it quietly.

This module imports nothing heavy: it is what a program's entry point loads before
torch and pydrake, whose imports turn a KeyboardInterrupt into an ImportError traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from types import FrameType

#: The exit code of a program stopped by Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED_EXIT_CODE = 130
#: The exit code of a program whose stdout was closed (128 + SIGPIPE, as shells report it).
BROKEN_PIPE_EXIT_CODE = 141

#: Every file written whole in this process (artifacts' atomic writes), in order: what an
#: interrupted program's line says it wrote.
_written: list[str] = []


def note_written(path: os.PathLike | str) -> None:
    """Records that `path` was written whole."""
    _written.append(str(path))


def written_since(mark: int) -> list[str]:
    """The files written whole since `mark` (a `written_mark()`), each once, in order."""
    return list(dict.fromkeys(_written[mark:]))


def written_mark() -> int:
    """Where `written_since` starts: the files written from now on."""
    return len(_written)


def written_line(mark: int, nothing: str = "nothing written") -> str:
    """What was written since `mark`, as an interrupted program says it."""
    files = written_since(mark)
    if not files:
        return nothing
    shown = ", ".join(files[:4]) + (f" and {len(files) - 4} more" if len(files) > 4 else "")
    return f"wrote {shown} whole"


def interrupted(what_remains: str) -> int:
    """One line on stderr saying what an interrupted program leaves; its exit code."""
    print(f"interrupted: {what_remains}", file=sys.stderr)
    return INTERRUPTED_EXIT_CODE


def _exit_at_start_up(signum: int, frame: object) -> None:
    # Nothing is written while a program loads, so it ends here and now: a raised
    # KeyboardInterrupt would surface from inside an import as an ImportError.
    interrupted("stopped while starting; nothing written")
    sys.stderr.flush()
    os._exit(INTERRUPTED_EXIT_CODE)


def _held_here(frame: FrameType | None) -> bool:
    """Whether `frame` runs inside an import or a finaliser: a KeyboardInterrupt raised
    there becomes an ImportError traceback (pybind11's modules: torch's, pydrake's) or a
    "Exception ignored" line the program runs on after."""
    while frame is not None:
        code = frame.f_code
        if code.co_filename.startswith("<frozen importlib") or code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _interrupt(signum: int, frame: FrameType | None) -> None:
    # Raised where the program's own handling sees it: an import or a finaliser under way
    # gets it again a moment later, once it is done.
    if _held_here(frame):
        threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start()
        return
    raise KeyboardInterrupt


def _stdout_closed() -> int:
    # Python's advice: whatever is still buffered goes nowhere, and no BrokenPipeError
    # when the interpreter flushes stdout at exit.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return BROKEN_PIPE_EXIT_CODE


def run_program(module: str, argv: list[str] | None = None) -> int:
    """Imports the program `module` and returns its `main(argv)`: a Ctrl-C while it loads,
    or before its main's own handling, is one line and exit 130; one as it exits is
    ignored (it has done its work). A Ctrl-C ignored by the caller (a background job)
    stays ignored. A closed stdout (`| head -1`) is exit 141, with no traceback."""
    catching = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if catching:
        signal.signal(signal.SIGINT, _exit_at_start_up)
    try:
        main = importlib.import_module(module).main
    finally:
        if catching:
            signal.signal(signal.SIGINT, _interrupt)
    mark = written_mark()
    try:
        code = main(argv)
        sys.stdout.flush()  # here, where a closed pipe is caught
    except KeyboardInterrupt:  # outside the program's own handling (its arguments read)
        code = interrupted(f"stopped; {written_line(mark)}")
    except BrokenPipeError:
        code = _stdout_closed()
    if catching:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


class ProgramParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, "error: ...", as a program's own
    refusals are (argparse prints the whole usage first), and whose usage names the
    command a user types: `module` (the program's `__name__`) gives
    `python -m drake_metaloco.NAME`. Its description (the module docstring) is shown as
    written: its example commands on lines of their own, not run into the text."""

    def __init__(self, *args, module: str | None = None, **kwargs) -> None:
        if module is not None:  # a benchmark script names its `prog` itself
            kwargs.setdefault("prog", f"python -m drake_metaloco.{module.rsplit('.', 1)[-1]}")
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D102 (argparse's)
        self.exit(2, f"error: {message} (--help lists the options)\n")


def checked_threads(threads: object, flag: str = "--threads") -> int:
    """`threads` if it is an integer from 1 to this machine's cores, else a ValueError
    naming `flag` and that range: more threads than cores only contend (and 100 000 of
    them crash torch)."""
    cores = os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= cores:
        raise ValueError(f"{flag} must be in [1, {cores}] (this machine's cores), got {threads}")
    return threads


def thread_count(text: str) -> int:
    """An argparse `type` for a --threads flag: `checked_threads` of the integer `text`."""
    try:
        return checked_threads(int(text), "it")
    except ValueError as error:
        message = str(error) if "cores" in str(error) else f"needs an integer, got {text!r}"
        raise argparse.ArgumentTypeError(message) from None
