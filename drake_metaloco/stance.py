"""`python -m drake_metaloco.stance`: see `drake_metaloco.programs.stance`."""

if __name__ == "__main__":
    # The program is imported after Ctrl-C's handling is in place (see run_program).
    from drake_metaloco.programs.cli import run_program

    raise SystemExit(run_program("drake_metaloco.programs.stance"))

from drake_metaloco.programs.stance import main  # noqa: E402, F401 (imported, not run)
