"""Tests that run a system tool skip on a machine without it, naming the Debian package
to install, and fail under CI=true (tests/conftest.py: the `needs_tool` marker)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "test, package",
    [
        ("tests/test_diagrams.py::test_diagram_shows_the_scenarios_blocks", "graphviz"),
        ("tests/test_replay_in_browser.py", "chromium"),
    ],
)
def test_a_missing_tool_is_a_skip_naming_its_package_except_under_ci(tmp_path, test, package):
    environment = os.environ | {"PATH": str(tmp_path)}  # no tool on it
    environment.pop("CI", None)

    def pytest_run(**extra):
        return subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-rsf", test],
            cwd=ROOT,
            env=environment | extra,
            capture_output=True,
            text=True,
            timeout=300,
        )

    skipped = pytest_run()
    assert skipped.returncode == 0, skipped.stdout[-2000:]
    assert f"apt-get install -y {package}" in skipped.stdout and " skipped" in skipped.stdout
    failed = pytest_run(CI="true")
    assert failed.returncode == 1, failed.stdout[-2000:]
    assert "CI=true and needs" in failed.stdout and f"apt-get install -y {package}" in failed.stdout
