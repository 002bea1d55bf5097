"""What every program's command line does the same way: a bad argument is one line and
exit 2; Ctrl-C is one line and exit 130, from the program's first line on.

This module imports nothing heavy: it is what a program's entry point loads before
torch and pydrake, whose imports turn a KeyboardInterrupt into an ImportError traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

#: The exit code of a program stopped by Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED_EXIT_CODE = 130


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


def run_program(module: str, argv: list[str] | None = None) -> int:
    """Imports the program `module` and returns its `main(argv)`: a Ctrl-C while it loads,
    or before its main's own handling, is one line and exit 130. A Ctrl-C ignored by the
    caller (a background job) stays ignored."""
    catching = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if catching:
        signal.signal(signal.SIGINT, _exit_at_start_up)
    try:
        main = importlib.import_module(module).main
    finally:
        if catching:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return main(argv)
    except KeyboardInterrupt:  # outside the program's own handling (its arguments read)
        return interrupted("stopped")


class ProgramParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, "error: ...", as a program's own
    refusals are (argparse prints the whole usage first), and whose usage names the
    command a user types: `module` (the program's `__name__`) gives
    `python -m drake_metaloco.NAME`."""

    def __init__(self, *args, module: str | None = None, **kwargs) -> None:
        if module is not None:  # a benchmark script names its `prog` itself
            kwargs.setdefault("prog", f"python -m drake_metaloco.{module.rsplit('.', 1)[-1]}")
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
