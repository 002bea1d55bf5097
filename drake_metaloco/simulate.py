"""`python -m drake_metaloco.simulate`: see `drake_metaloco.programs.simulate`."""

from drake_metaloco.programs.simulate import main

if __name__ == "__main__":
    raise SystemExit(main())
