"""`python -m drake_metaloco.stance`: see `drake_metaloco.programs.stance`."""

from drake_metaloco.programs.stance import main

if __name__ == "__main__":
    raise SystemExit(main())
