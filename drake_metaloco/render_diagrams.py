"""`python -m drake_metaloco.render_diagrams`: see `drake_metaloco.programs.render_diagrams`."""

from drake_metaloco.programs.render_diagrams import main

if __name__ == "__main__":
    raise SystemExit(main())
