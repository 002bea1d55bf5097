"""`python -m drake_metaloco COMMAND [ARGS...]`, one entry point for every program."""

import sys

from drake_metaloco.programs.cli import run_program

COMMANDS = {
    "simulate": "drake_metaloco.programs.simulate",
    "train": "drake_metaloco.programs.train",
    "meta_train": "drake_metaloco.programs.meta_train",
    "evaluate": "drake_metaloco.studies.evaluate",
    "stance": "drake_metaloco.programs.stance",
    "render_diagrams": "drake_metaloco.programs.render_diagrams",
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in COMMANDS:
        asked = f"unknown command {argv[0]!r}; " if argv and argv[0] not in ("-h", "--help") else ""
        print(
            f"{asked}usage: python -m drake_metaloco COMMAND [ARGS...], COMMAND one of "
            f"{', '.join(COMMANDS)} (COMMAND --help for its own)",
            file=sys.stderr,
        )
        return 0 if argv and not asked else 2
    return run_program(COMMANDS[argv[0]], argv[1:])


def simulate() -> int:
    """The `drake-metaloco-simulate` command."""
    return run_program(COMMANDS["simulate"])


if __name__ == "__main__":
    sys.exit(main())
