"""The learning package stands alone: no Drake, and its benchmark runs."""

import subprocess
import sys

from drake_metaloco.learning import benchmark


def test_learning_imports_nothing_from_drake_or_the_rest_of_the_project():
    code = (
        "import sys, drake_metaloco.learning;"
        "bad = [m for m in sys.modules if m.startswith('pydrake')"
        " or (m.startswith('drake_metaloco.') and not m.startswith('drake_metaloco.learning'))];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_benchmark_measures_every_planner_at_ten_thousand_rows():
    rows = benchmark.measure(threads=1, repeats=1)
    assert [row["planner"] for row in rows] == ["random_shooting", "cem", "mppi"]
    assert all(row["model_rows"] == 10_000 and row["step_ms"] > 0 for row in rows)
