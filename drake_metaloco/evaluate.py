"""`python -m drake_metaloco.evaluate`: see `drake_metaloco.studies.evaluate`."""

from drake_metaloco.studies.evaluate import main

if __name__ == "__main__":
    raise SystemExit(main())
