"""`python -m drake_metaloco.simulate`: see `drake_metaloco.programs.simulate`."""

if __name__ == "__main__":
    # The program is imported after Ctrl-C's handling is in place (see run_program).
    from drake_metaloco.programs.cli import run_program

    raise SystemExit(run_program("drake_metaloco.programs.simulate"))

from drake_metaloco.programs.simulate import main  # noqa: E402, F401 (imported, not run)
