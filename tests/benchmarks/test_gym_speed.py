"""benchmarks/gym_speed.py: the environment's steps per second, and its report."""

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")

ROOT = Path(__file__).resolve().parents[2]
SPEED = ROOT / "benchmarks" / "gym_speed.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SPEED), *args], capture_output=True, text=True, timeout=300
    )


def test_the_report_gives_the_steps_per_second(tmp_path):
    done = _run("--steps", "60", "--repeats", "2", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = (tmp_path / "report.md").read_text()
    assert report == done.stdout
    assert "median of 2 runs of 60 steps" in report and "steps/s" in report


def test_a_count_below_one_is_refused_and_nothing_is_written(tmp_path):
    refused = _run("--steps", "0", "--out", str(tmp_path / "out"))
    assert refused.returncode == 2 and "--steps" in refused.stderr
    assert "Traceback" not in refused.stderr and not (tmp_path / "out").exists()
