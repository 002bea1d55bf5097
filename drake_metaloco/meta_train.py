"""`python -m drake_metaloco.meta_train`: see `drake_metaloco.programs.meta_train`."""

from drake_metaloco.programs.meta_train import main

if __name__ == "__main__":
    raise SystemExit(main())
