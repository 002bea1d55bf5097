"""`python -m drake_metaloco.train`: see `drake_metaloco.programs.train`."""

from drake_metaloco.programs.train import main

if __name__ == "__main__":
    raise SystemExit(main())
