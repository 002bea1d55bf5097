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


def test_the_build_your_own_diagram_page_runs_as_written():
    page = (ROOT / "docs" / "build-your-own-diagram.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.DOTALL)
    assert blocks, "the page has no Python example"
    for code in blocks:
        result = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
        )
        assert result.returncode == 0, result.stderr[-3000:]
