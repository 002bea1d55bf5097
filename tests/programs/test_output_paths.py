"""Every output flag of every program (the commands and the benchmark scripts, found from
their parsers) refuses a path into what the project ships, directly or through a symlink,
an empty path, and two outputs on one file: exit 2, one line, nothing changed."""

import argparse
import hashlib
import importlib
import importlib.util
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

from drake_metaloco.__main__ import COMMANDS
from drake_metaloco.programs import output_paths, train
from drake_metaloco.programs.output_paths import OutputError, check_output_paths, output_path

ROOT = Path(__file__).resolve().parents[2]
#: The path flags that name what a program reads, never writes. A new path flag must be
#: one of these or an output (type `output_path`): the walk below then tries it.
INPUTS = {"--scenario-file", "--recipe", "--training-log", "--mutants", "--expert-log"}
#: Shipped files and folders each output flag is pointed at (from the repository root).
TARGETS = (
    "models/learned/experts/default/expert.json",
    "models/learned/meta/four_conditions/meta_model.pt",
    "results/table1/report.md",
    "results/table1/series",
    "models/learned/experts/default",  # train's own kind of folder, but a finished one
    "models/learned/meta/four_conditions",  # meta_train's, likewise
)
WATCHED = (
    "models/learned/experts/default",
    "models/learned/meta/four_conditions",
    "results/table1",
)


def _programs() -> dict[str, object]:
    """Every program: the commands of `python -m drake_metaloco` and benchmarks/*.py."""
    programs = {name: importlib.import_module(module) for name, module in COMMANDS.items()}
    sys.path.insert(0, str(ROOT / "benchmarks"))
    for script in sorted((ROOT / "benchmarks").glob("*.py")):
        if "def main(" in script.read_text():
            spec = importlib.util.spec_from_file_location(f"benchmark_{script.stem}", script)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            programs[f"benchmarks/{script.name}"] = module
    return programs


PROGRAMS = _programs()


class _ParsedError(Exception):
    """Raised in place of parsing: the program's parser is caught."""


def _parser(program, monkeypatch) -> argparse.ArgumentParser:
    caught = []

    def catch(self, args=None, namespace=None):
        caught.append(self)
        raise _ParsedError

    with monkeypatch.context() as patch:
        patch.setattr(argparse.ArgumentParser, "parse_args", catch)
        with pytest.raises(_ParsedError):
            _main(program, [])
    return caught[0]


def _main(program, argv: list[str]) -> int:
    """The program's exit code for `argv` (an argparse refusal's SystemExit included)."""
    saved = sys.argv
    sys.argv = ["program", *argv]
    try:
        takes_argv = bool(inspect.signature(program.main).parameters)
        return program.main(argv) if takes_argv else program.main()
    except SystemExit as exit:
        return exit.code
    finally:
        sys.argv = saved


def _output_flags(parser) -> list[str]:
    return [
        max(action.option_strings, key=len)
        for action in parser._actions
        if action.type is output_path
    ]


def _required(parser, tried: str, tmp_path) -> list[str]:
    """Values for the parser's required options other than `tried` (none of them read)."""
    argv = []
    for action in parser._actions:
        if action.required and action.option_strings and tried not in action.option_strings:
            argv += [action.option_strings[0], str(tmp_path / "unused")]
    for group in parser._mutually_exclusive_groups:
        if group.required:
            argv += [group._group_actions[0].option_strings[0], str(tmp_path / "unused")]
    return argv


def _digests() -> dict[str, str]:
    return {
        str(path): hashlib.sha256(path.read_bytes()).hexdigest()
        for folder in WATCHED
        for path in sorted((ROOT / folder).rglob("*"))
        if path.is_file()
    }


@pytest.fixture
def refused_line(capsys):
    def run(program, argv) -> str:
        capsys.readouterr()
        code = _main(program, [str(arg) for arg in argv])
        lines = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (argv, lines)
        return lines[0]

    return run


def test_every_path_flag_is_an_output_or_an_input(monkeypatch):
    outputs = 0
    for name, program in PROGRAMS.items():
        for action in _parser(program, monkeypatch)._actions:
            flag = max(action.option_strings, key=len, default=action.dest)
            if action.type is output_path:
                outputs += 1
            elif action.type is Path or any(
                word in action.dest for word in ("out", "dir", "json", "file", "path", "csv")
            ):
                assert flag in INPUTS, f"{name} {flag}: an output? give it type=output_path"
    assert outputs >= 12, outputs


def test_every_output_flag_refuses_a_shipped_path_direct_or_through_a_symlink(
    tmp_path, monkeypatch, refused_line
):
    monkeypatch.chdir(ROOT)
    before = _digests()
    assert len(before) > 5
    links = tmp_path / "links"
    links.mkdir()
    (links / "models").symlink_to(ROOT / "models")
    (links / "results").symlink_to(ROOT / "results")
    (links / "expert.json").symlink_to(ROOT / TARGETS[0])  # a link to a file itself
    cases = 0
    for name, program in PROGRAMS.items():
        parser = _parser(program, monkeypatch)
        for flag in _output_flags(parser):
            for target in (
                *TARGETS,
                *(links / target for target in TARGETS),
                links / "expert.json",
            ):
                stat = (ROOT / target).resolve().stat()
                line = refused_line(program, [*_required(parser, flag, tmp_path), flag, target])
                assert str(target) in line, (name, flag, line)
                after = (ROOT / target).resolve().stat()
                assert (after.st_mtime_ns, after.st_size) == (stat.st_mtime_ns, stat.st_size)
                cases += 1
    assert cases >= 12 * 13, cases
    assert _digests() == before


def test_every_output_flag_refuses_an_empty_path(tmp_path, monkeypatch, refused_line):
    monkeypatch.chdir(tmp_path)
    for program in PROGRAMS.values():
        parser = _parser(program, monkeypatch)
        for flag in _output_flags(parser):
            line = refused_line(program, [*_required(parser, flag, tmp_path), flag, ""])
            assert f"argument {flag}: an empty path" in line
    assert list(tmp_path.iterdir()) == []


def test_two_outputs_of_one_command_on_one_file_are_refused(tmp_path, monkeypatch, refused_line):
    (tmp_path / "link.html").symlink_to(tmp_path / "out.html")
    tried = 0
    for program in PROGRAMS.values():
        parser = _parser(program, monkeypatch)
        flags = _output_flags(parser)
        for first, second in zip(flags, flags[1:], strict=False):
            for other in ("out.html", "link.html"):
                argv = [first, tmp_path / "out.html", second, tmp_path / other]
                line = refused_line(program, [*_required(parser, first, tmp_path), *argv])
                assert "are one file" in line and first in line and second in line
                tried += 1
    assert tried >= 4  # simulate's --output and --metrics-json, peers' --work-dir and --out
    simulate = PROGRAMS["simulate"]
    argv = ["--output", tmp_path / "m.conditions.csv", "--metrics-json", tmp_path / "m.json"]
    assert "conditions CSV" in refused_line(simulate, argv)  # the file written beside one
    assert sorted(path.name for path in tmp_path.iterdir()) == ["link.html"]


def test_the_command_that_makes_an_artifact_may_write_it_and_nothing_around_it(tmp_path):
    experts, results = ROOT / "models/learned/experts", ROOT / "results"
    allowed = {"--out": ["models/learned/experts/*"]}
    check_output_paths({"--out": experts / "not_yet_made"}, allowed)  # remade or continued
    for path in (experts, experts / "default" / "sub", ROOT / "models/learned/meta/x"):
        with pytest.raises(OutputError, match="which the project ships"):
            check_output_paths({"--out": path}, allowed)
    studies = {"--out": output_paths.study_outputs("table1")}
    for path in (results / "table1", results / "table1-episodes3"):
        check_output_paths({"--out": path}, studies)
    for path in (results, results / "expert", results / "table1" / "series"):
        with pytest.raises(OutputError, match=r"only to results/table1 or results/table1-OPTIONS"):
            check_output_paths({"--out": path}, studies)
    check_output_paths({"--out": tmp_path / "runs", "--output": ROOT / "outputs" / "x.html"})
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    with pytest.raises(OutputError, match="Symlink loop from .*; choose another path"):
        check_output_paths({"--out": tmp_path / "loop" / "x"})


def test_a_run_of_ones_own_in_a_shipped_expert_folder_is_continued(tmp_path, monkeypatch, refused):
    """The rule lets train continue a run in models/learned/experts/NAME (here a stand-in
    tree): its checkpoint is read, not refused as a shipped path."""
    shipped = tmp_path / "models" / "learned"
    monkeypatch.setattr(
        output_paths,
        "shipped_folders",
        lambda: {shipped: "models/learned", tmp_path / "r": "results"},
    )
    run = shipped / "experts" / "mine"
    run.mkdir(parents=True)
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    (run / "recipe.yaml").write_text("condition: default\n")
    assert "cannot read checkpoint" in refused(train, ["--out", run])
    assert "which the project ships" in refused(train, ["--out", run / "below"])


def test_simulate_refuses_as_a_user_runs_it(tmp_path):
    (tmp_path / "link").symlink_to(ROOT / "models/learned/experts/default")
    before = (ROOT / TARGETS[0]).read_bytes()
    done = subprocess.run(
        [sys.executable, "-m", "drake_metaloco.simulate", "--duration", "0.1"]
        + ["--output", str(tmp_path / "link" / "expert.json")],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "it resolves to models/learned/experts/default" in (
        done.stderr
    )
    assert (ROOT / TARGETS[0]).read_bytes() == before
