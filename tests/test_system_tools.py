"""Tests that run a system tool or import an optional package skip on a machine without it,
naming what to install, and fail under CI=true (tests/conftest.py: the `needs_tool` and
`needs_package` markers)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _skipped_then_failed_under_ci(command: list[str], environment: dict[str, str]):
    """`command` (a pytest run) without CI and then with CI=true: (skipped, failed) runs,
    each checked for its exit code."""
    environment = dict(environment)
    environment.pop("CI", None)
    runs = []
    for extra, code in (({}, 0), ({"CI": "true"}, 1)):
        run = subprocess.run(
            command, cwd=ROOT, env=environment | extra, capture_output=True, text=True, timeout=300
        )
        assert run.returncode == code, run.stdout[-2000:]
        runs.append(run)
    return runs


@pytest.mark.parametrize(
    "test, package",
    [
        ("tests/test_diagrams.py::test_diagram_shows_the_scenarios_blocks", "graphviz"),
        ("tests/test_replay_in_browser.py", "chromium"),
    ],
)
def test_a_missing_tool_is_a_skip_naming_its_package_except_under_ci(tmp_path, test, package):
    skipped, failed = _skipped_then_failed_under_ci(
        [sys.executable, "-m", "pytest", "-q", "-rsf", test],
        os.environ | {"PATH": str(tmp_path)},  # no tool on it
    )
    assert f"apt-get install -y {package}" in skipped.stdout and " skipped" in skipped.stdout
    assert "CI=true and needs" in failed.stdout and f"apt-get install -y {package}" in failed.stdout


#: Runs pytest with one top-level package hidden from the import system, as if not installed.
HIDDEN_PACKAGE_PYTEST = """
import importlib.machinery, sys
import pytest
hidden = sys.argv[1]

class Hiding(importlib.machinery.PathFinder):
    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name.partition(".")[0] == hidden:
            return None
        return super().find_spec(name, path, target)

sys.meta_path = [Hiding if f is importlib.machinery.PathFinder else f for f in sys.meta_path]
sys.exit(pytest.main(sys.argv[2:]))
"""


@pytest.mark.parametrize(
    "test, module, install",
    [
        (
            "tests/gym/test_peers.py::test_pets_refuses_a_budget_within_its_random_exploration_"
            "and_unknown_settings",
            "mbrl",
            "pip install --no-deps mbrl==0.2.0",
        ),
        (
            "tests/gym/test_peers.py::test_the_peers_command_continues_a_run_from_its_checkpoint",
            "stable_baselines3",
            'pip install -e ".[peers]"',
        ),
    ],
)
def test_a_missing_package_is_a_skip_naming_its_install_except_under_ci(test, module, install):
    command = [sys.executable, "-c", HIDDEN_PACKAGE_PYTEST, module, "-q", "-rsf", test]
    skipped, failed = _skipped_then_failed_under_ci(
        command + ["-p", "no:cacheprovider"], os.environ
    )
    assert f"needs {module}: {install}" in skipped.stdout and " skipped" in skipped.stdout
    assert f"CI=true and needs {module}: {install}" in failed.stdout
