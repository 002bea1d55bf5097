"""The learning package stands alone: no Drake."""

import subprocess
import sys


def test_learning_imports_nothing_from_drake_or_the_rest_of_the_project():
    code = (
        "import sys, drake_metaloco.learning;"
        "bad = [m for m in sys.modules if m.startswith('pydrake')"
        " or (m.startswith('drake_metaloco.') and not m.startswith('drake_metaloco.learning'))];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
