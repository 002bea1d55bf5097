"""Every program's --help: the command a user types, and help text for every flag."""

import contextlib
import importlib
import io

import pytest

from drake_metaloco.__main__ import COMMANDS
from drake_metaloco.programs.cli import ProgramParser

PROGRAMS = COMMANDS


class _ParsedError(Exception):
    pass


def _parser(module: str, monkeypatch) -> ProgramParser:
    """The parser the program's main builds (caught when it parses)."""
    built = []

    def capture(self, *args, **kwargs):
        built.append(self)
        raise _ParsedError

    monkeypatch.setattr(ProgramParser, "parse_args", capture)
    with pytest.raises(_ParsedError):
        importlib.import_module(module).main([])
    monkeypatch.undo()
    return built[0]


@pytest.mark.parametrize("name", list(PROGRAMS))
def test_help_names_the_command_and_explains_every_flag(name, monkeypatch):
    parser = _parser(PROGRAMS[name], monkeypatch)
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    assert out.getvalue().startswith(f"usage: python -m drake_metaloco.{name} ")
    for action in parser._actions:
        assert action.help, f"{name} {action.option_strings} has no help text"


@pytest.mark.parametrize("name", list(PROGRAMS))
def test_help_shows_the_description_as_written(name, monkeypatch):
    """The docstring's example commands stay on lines of their own (render_diagrams' ran
    into its text once)."""
    parser = _parser(PROGRAMS[name], monkeypatch)
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    shown = out.getvalue().splitlines()
    written = [line for line in parser.description.splitlines() if line.strip()]
    assert written and all(line in shown for line in written), (name, out.getvalue())
