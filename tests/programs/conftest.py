"""Shared fixtures of the program tests."""

import pytest


@pytest.fixture
def refused(capsys):
    """refused(program, argv) -> the one line `program.main(argv)` refuses with: exit 2,
    one line on stderr starting "error: ", no traceback."""

    def run(program, argv) -> str:
        capsys.readouterr()
        assert program.main([str(arg) for arg in argv]) == 2, argv
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (argv, lines)
        return lines[0]

    return run
