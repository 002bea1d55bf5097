"""The one file format of learned models: a tagged, versioned dict for `torch.save`.

Everything in it is a tensor or a plain value, so files load with
`torch.load(weights_only=True)`: a shipped or downloaded model cannot run code.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from typing import Any

import torch


def save_tagged(path: str | os.PathLike, tag: str, version: int, contents: dict[str, Any]) -> None:
    """Writes `contents` with the format `tag` and `version` (its metadata must be plain)."""
    check_plain(contents.get("metadata"), "metadata")
    torch.save({"format": tag, "format_version": version, **contents}, path)


def load_tagged(path: str | os.PathLike, tag: str, version: int, what: str) -> dict[str, Any]:
    """The dict a `save_tagged(path, tag, version, ...)` wrote.

    Raises FileNotFoundError, or ValueError naming the file and `what` it should hold
    for an unreadable or corrupted file, another format or another version.
    """
    if not os.path.exists(path):
        raise FileNotFoundError(f"no {what} file at {path}")
    contents = safe_torch_load(path, what)
    if not isinstance(contents, dict) or contents.get("format") != tag:
        raise ValueError(f"{path}: not a {what} file (no '{tag}' tag)")
    found = contents.get("format_version")
    if found != version:
        raise ValueError(f"{path}: {what} format version {found}, this code reads {version}")
    return contents


def safe_torch_load(path: str | os.PathLike, what: str) -> Any:
    """`torch.load(path, weights_only=True)`: tensors and plain values only, so nothing in
    the file runs. A ValueError of one line naming the file and `what` it should hold for
    one that is unreadable, corrupted or holds anything else (a pickled object, code)."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        raise ValueError(
            f"{path}: refused: a {what} file holds only tensors and plain values, this one "
            f"{_refusal(error)}"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path}: not a readable {what} file ({_one_line(error)})") from None
    except Exception as error:  # the unpickler raises many kinds on corrupted data
        raise ValueError(f"{path}: not a readable {what} file ({error!r})") from None


def _refusal(error: BaseException) -> str:
    """What torch's weights-only unpickler refused, in a few words (its message is a page
    that suggests loading with weights_only=False, which would run the file's code)."""
    for line in str(error).splitlines():
        if "GLOBAL" in line or "Unsupported" in line:
            return f"asks for more ({line.strip().rstrip('.')}); nothing in it was run"
    return f"is not one ({_one_line(error)[:200]}); nothing in it was run"


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def check_plain(value: Any, where: str) -> None:
    """Raise TypeError unless ``value`` is built from plain, safely loadable types."""
    if value is None or isinstance(value, str | bool | int | float):
        return
    if isinstance(value, list | tuple):
        for index, item in enumerate(value):
            check_plain(item, f"{where}[{index}]")
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise TypeError(f"{where} has a non-str key {key!r}")
            check_plain(item, f"{where}[{key!r}]")
        return
    raise TypeError(f"{where} is a {type(value).__name__}; only plain values can be saved")
