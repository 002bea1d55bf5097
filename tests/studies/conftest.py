"""Shared fixtures of the study tests: the CLI, a quick study, a skip without the expert."""

import subprocess
import sys

import pytest

from drake_metaloco.blocks.controllers.mpc import shipped_experts
from drake_metaloco.studies.evaluate import evaluate


@pytest.fixture
def default_expert():
    """Skips a test that runs episodes of the shipped default expert where it is missing."""
    if "default" not in shipped_experts():
        pytest.skip("no shipped default expert")


@pytest.fixture
def velocity_study(default_expert):
    """velocity_tracking (4 episodes of the default expert a run) with short episodes:
    velocity_study(out, episodes=2, **evaluate's other options) -> the summary."""

    def run(out, *, episodes=2, duration_s=0.3, **options):
        options = {"workers": 1, "progress": False} | options
        return evaluate(
            "velocity_tracking", episodes=episodes, out=out, duration_s=duration_s, **options
        )

    return run


@pytest.fixture
def evaluate_cli(tmp_path):
    """Runs `python -m drake_metaloco.evaluate ARGS` in tmp_path; returns the process."""

    def run(*args):
        return subprocess.run(
            [sys.executable, "-m", "drake_metaloco.evaluate", *args],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )

    return run
