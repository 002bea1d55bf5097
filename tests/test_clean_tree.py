"""The suite leaves the working tree as it found it: every test writes into tmp_path,
never a study folder, a replay or a model into the checkout (a run of
tests/programs/test_outputs.py once left results/pushes-episodes20/ there). Runs last
(tests/conftest.py orders it)."""

import pytest


def test_the_suite_leaves_no_new_or_changed_file_in_the_checkout(tree_changes):
    changes = tree_changes()
    if changes is None:
        pytest.skip("not a git checkout")
    assert changes == [], "left in the checkout by the tests (git status --porcelain --ignored)"
