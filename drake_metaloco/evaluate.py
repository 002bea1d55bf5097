"""`python -m drake_metaloco.evaluate`: see `drake_metaloco.studies.evaluate`."""

if __name__ == "__main__":
    # The program is imported after Ctrl-C's handling is in place (see run_program).
    from drake_metaloco.programs.cli import run_program

    raise SystemExit(run_program("drake_metaloco.studies.evaluate"))

from drake_metaloco.studies.evaluate import main  # noqa: E402, F401 (imported, not run)
