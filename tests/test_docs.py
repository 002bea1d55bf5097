"""The documentation site: it builds with warnings as errors, and its examples run."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_documentation_site_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("mkdocs", reason="the [docs] extra is not installed")
    site = tmp_path / "site"
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env=os.environ | {"NO_MKDOCS_2_WARNING": "1"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    api = (site / "api" / "index.html").read_text()
    assert "MakeScenarioDiagram" in api and "ForwardModel" in api
    # The reports are included from results/, not retyped: the page shows the report's rows.
    table1 = (ROOT / "results" / "table1" / "report.md").read_text()
    first_row = next(line for line in table1.splitlines() if line.startswith("| meta"))
    assert first_row.split("|")[2].strip() in (site / "index.html").read_text()


@pytest.mark.parametrize("page", ["docs/build-your-own-diagram.md", "README.md"])
def test_the_python_examples_run_as_written(page):
    page = (ROOT / page).read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.DOTALL)
    assert blocks, "the page has no Python example"
    for code in blocks:
        result = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
        )
        assert result.returncode == 0, result.stderr[-3000:]


def test_the_front_page_is_short_and_links_only_to_what_exists():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    targets = re.findall(r"\]\((?!https?://)([^)#]+)\)", readme)
    assert targets and all((ROOT / target).exists() for target in targets), targets
