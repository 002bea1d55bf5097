"""Where a program may write: never into what the project ships (the models in
`models/learned/`, the studies and reports in `results/`), unless the command was asked for
exactly that artifact (`train --out models/learned/experts/NAME`, `evaluate --study S --out
results/S`, a benchmark's own `results/NAME`).

The one rule every program's output flags go through, checked before any work: a path is
resolved first (symlinks followed), so a link made elsewhere is no way in; an empty path is
refused (it would be the working directory); two outputs of one command on one file are
refused. An output flag is one whose argparse type is `output_path`: that is how
`check_outputs`, and the test that walks every program's flags, find them. This module
imports nothing heavy, so that a benchmark script's `--help` stays fast.
"""

from __future__ import annotations

import argparse
import contextlib
import fnmatch
import sys
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from importlib import resources
from pathlib import Path


class OutputError(ValueError):
    """An output a program must not or cannot write: a shipped artifact, a finished model
    or study it does not continue, a folder another process writes, a directory or device
    where a file goes. (Defined here, where nothing heavy is imported, so that a benchmark
    script's parser can use this module; `artifacts` is its programs' import.)"""


#: The shipped folders, as messages name them.
SHIPPED = ("models/learned", "results")
#: Where the shipped experts and meta-trained models are, each a folder of its own.
EXPERTS, META_MODELS = "models/learned/experts", "models/learned/meta"


def study_outputs(study: str | None) -> list[str]:
    """The shipped folders a study's command may write: its own, results/STUDY, and one of
    other options, results/STUDY-OPTIONS (the `evaluate` default for those); none for no
    study."""
    return [f"{SHIPPED[1]}/{study}", f"{SHIPPED[1]}/{study}-*"] if study else []


def default_output(
    study_name: str, episodes: int, seed: int, duration_s: float | None, default_episodes: int
) -> Path:
    """results/STUDY for the study as shipped; with other options a folder of their own
    (results/STUDY-episodes3-seed5-duration2), so a quick run never rewrites the shipped one."""
    parts = [study_name]
    if episodes != default_episodes:
        parts.append(f"episodes{episodes}")
    if seed:
        parts.append(f"seed{seed}")
    if duration_s:
        parts.append(f"duration{duration_s:g}")
    return Path(SHIPPED[1]) / "-".join(parts)


def output_path(text: str) -> Path:
    """The argparse type of every output flag: a path, never an empty one."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path names no file or folder; give one")
    return Path(text)


def shipped_folders() -> dict[Path, str]:
    """Each shipped folder (resolved) and its name: the installed models' and, in a
    checkout, the checkout's models and results."""
    folders = {Path(str(resources.files("drake_metaloco.models"))) / "learned": SHIPPED[0]}
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / "pyproject.toml").is_file():
        folders[checkout / "models" / "learned"] = SHIPPED[0]
        folders[checkout / "results"] = SHIPPED[1]
    return {folder.resolve(): name for folder, name in folders.items()}


def shipped_name(path: Path) -> str | None:
    """`path` (resolved) as a path in a shipped folder, e.g. "results/table1/report.md";
    None where it lies outside them."""
    for folder, name in shipped_folders().items():
        if path == folder or path.is_relative_to(folder):
            return "/".join((name, *path.relative_to(folder).parts))
    return None


def _matches(name: str, pattern: str) -> bool:
    """Whether a shipped name is the artifact `pattern` names ("*" is one folder's name)."""
    parts, wanted = name.split("/"), pattern.split("/")
    return len(parts) == len(wanted) and all(map(fnmatch.fnmatchcase, parts, wanted))


def _shown(pattern: str) -> str:
    return pattern.replace("/*", "/NAME").replace("-*", "-OPTIONS")


def _resolved(flag: str, path: Path | str) -> Path:
    """`path` resolved; an OutputError for an empty path or one that no file can have (a
    symlink loop, a name too long, a NUL byte)."""
    if not str(path).strip():
        raise OutputError(f"{flag}: an empty path names no file or folder; give one")
    try:
        resolved = Path(path).resolve()
        resolved.stat()
    except (FileNotFoundError, NotADirectoryError):
        pass  # not made yet, or below a file (refused by the program's own folder check)
    except (OSError, RuntimeError, ValueError) as error:
        reason = getattr(error, "strerror", None) or error
        raise OutputError(f"{flag} {short_path(path)}: {reason}; choose another path") from None
    return resolved


def short_path(path: Path | str, limit: int = 80) -> str:
    """`path` as a message shows it: a long one cut in the middle, its length said."""
    text = str(path)
    if len(text) <= limit:
        return text
    return f"{text[: limit // 2]}…{text[-limit // 4 :]} ({len(text)} characters)"


def check_output_paths(
    paths: Mapping[str, Path | str | None], allowed: Mapping[str, Sequence[str]] | None = None
) -> None:
    """Raises OutputError (one line) where an output of `paths` (flag: path; None for one not
    given) resolves into a shipped folder but is not one of the artifacts `allowed` names for
    its flag (patterns such as "models/learned/experts/*"), or where two outputs are one
    path. Nothing is made or written."""
    allowed = allowed or {}
    seen: dict[Path, str] = {}
    for flag, path in paths.items():
        if path is None:
            continue
        resolved = _resolved(flag, path)
        name = shipped_name(resolved)
        patterns = allowed.get(flag, ())
        if name is not None and not any(_matches(name, pattern) for pattern in patterns):
            root = next(folder for folder in SHIPPED if f"{name}/".startswith(f"{folder}/"))
            via = "" if Path(path) == Path(name) else f" (it resolves to {name})"
            only = " or ".join(_shown(pattern) for pattern in patterns)
            raise OutputError(
                f"{flag} {path} lies in {root}/{via}, which the project ships: write outside "
                f"{' and '.join(f'{folder}/' for folder in SHIPPED)}"
                + (f" (this command writes there only to {only})" if only else "")
            )
        if resolved in seen:
            raise OutputError(
                f"{flag} {path} and {seen[resolved]} are one file ({resolved}): give each "
                "output its own path"
            )
        seen[resolved] = f"{flag} {path}"


def output_flags(parser: argparse.ArgumentParser) -> list[tuple[str, str]]:
    """(flag, dest) of each of the parser's output flags (argparse type `output_path`)."""
    return [
        (max(action.option_strings, key=len), action.dest)
        for action in parser._actions
        if action.type is output_path
    ]


def check_outputs(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    allowed: Mapping[str, Sequence[str]] | None = None,
    extra: Iterable[tuple[str, Path | None]] = (),
) -> None:
    """`check_output_paths` of every output flag of `parser` as `args` give them (and the
    `extra` outputs a program derives from them, e.g. a file written beside one)."""
    paths = {flag: getattr(args, dest) for flag, dest in output_flags(parser)}
    check_output_paths({**paths, **dict(extra)}, allowed)


def check_writable_folder(flag: str, folder: Path) -> None:
    """Raises OutputError unless a file can be written in `folder` (read-only, another
    user's, a full disk): a folder made for the probe is removed again."""
    missing = [path for path in (folder, *folder.parents) if not path.exists()]
    for path in (folder, *folder.parents):
        if path.exists() and not path.is_dir():  # the wording of artifacts' folder check
            where = flag if path == folder else f"{flag} {folder}: its folder"
            raise OutputError(f"{where} {path} is a file, not a folder")
        if path.exists():
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise OutputError(
            f"cannot write {flag} {short_path(folder)}: {error.strerror or error}; choose a "
            "folder this user can write"
        ) from None
    finally:
        for path in missing:  # the deepest first
            with contextlib.suppress(OSError):
                path.rmdir()


def outputs_refused(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    allowed: Mapping[str, Sequence[str]] | None = None,
    *,
    writable: bool = True,
) -> bool:
    """`check_outputs` for a script without a handler of its own, its outputs folders that
    must be writable (unless `writable` is False: the program checks them itself): whether
    it refused, the refusal printed as one line, "error: ...", on stderr (exit 2 then)."""
    try:
        check_outputs(parser, args, allowed)
        for flag, dest in output_flags(parser):
            if writable and getattr(args, dest) is not None:
                check_writable_folder(flag, getattr(args, dest))
    except OutputError as error:
        print(f"error: {error}", file=sys.stderr)
        return True
    return False
