"""Running a benchmark script as a user does: `python benchmarks/NAME.py ARGS`."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def run_benchmark():
    """`run_benchmark(name, *args, timeout=600)`: benchmarks/`name`.py run with `args`,
    its output captured."""

    def run(name: str, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
        script = ROOT / "benchmarks" / f"{name}.py"
        return subprocess.run(
            [sys.executable, str(script), *args], capture_output=True, text=True, timeout=timeout
        )

    return run
