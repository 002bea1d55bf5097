"""`python -m drake_metaloco.meta_train`: see `drake_metaloco.programs.meta_train`."""

if __name__ == "__main__":
    # The program is imported after Ctrl-C's handling is in place (see run_program).
    from drake_metaloco.programs.cli import run_program

    raise SystemExit(run_program("drake_metaloco.programs.meta_train"))

from drake_metaloco.programs.meta_train import main  # noqa: E402, F401 (imported, not run)
