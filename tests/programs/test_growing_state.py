"""State that only grows: a finished run is never cut back, and a damaged file of a run
or a study is an error naming it (exit 2, one line, the folder left as it is), never a
traceback."""

import shutil
from pathlib import Path

import pytest
from test_train import tiny_recipe  # this folder is on the path (no __init__.py)

from drake_metaloco.programs import train
from drake_metaloco.studies import evaluate


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished tiny training run: 1 random and 2 MPC episodes."""
    root = tmp_path_factory.mktemp("run")
    recipe = tiny_recipe(root, episodes=2, duration_s=0.1)
    out = root / "run"
    assert train.main(["--recipe", str(recipe), "--out", str(out)]) == 0
    return recipe, out


def test_fewer_episodes_than_a_run_holds_is_refused_and_the_run_left_as_it_is(
    finished_run, tmp_path, refused
):
    recipe, source = finished_run
    out = tmp_path / "run"
    shutil.copytree(source, out)
    before = _snapshot(out)
    line = refused(train, ["--recipe", recipe, "--set", "episodes=1", "--out", out])
    assert f"{out} holds 3 finished episodes; episodes=1 (2 with the random ones)" in line
    assert "a run only grows (episodes=2 or more" in line
    assert _snapshot(out) == before


@pytest.mark.parametrize("damage", ["missing", "garbled"])
def test_a_missing_or_damaged_dataset_is_named_when_a_run_resumes(
    finished_run, tmp_path, refused, damage
):
    recipe, source = finished_run
    out = tmp_path / "run"
    shutil.copytree(source, out)
    dataset = out / "dataset.npz"
    if damage == "missing":
        dataset.unlink()
    else:
        dataset.write_bytes(dataset.read_bytes()[:100])
    before = _snapshot(out)
    line = refused(train, ["--recipe", recipe, "--set", "episodes=3", "--out", out])
    expected = "no dataset file at" if damage == "missing" else "not a readable dataset file"
    assert f"cannot resume {out}" in line and str(dataset) in line and expected in line
    assert _snapshot(out) == before


def test_a_damaged_dataset_to_start_from_is_named(finished_run, tmp_path, refused):
    _, source = finished_run
    expert = tmp_path / "expert"
    shutil.copytree(source, expert)
    (expert / "checkpoint.pt").unlink()
    (expert / "dataset.npz").write_text("not a dataset")
    argv = ["--set", f"init_from={expert}", "--set", "init_data=true", "--out", tmp_path / "o"]
    line = refused(train, argv)
    assert f"--set init_from={expert}: {expert / 'dataset.npz'}: not a readable" in line
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory):
    """velocity_tracking, 1 episode per cell (2 episodes) of 0.3 s."""
    out = tmp_path_factory.mktemp("study") / "velocity"
    argv = ["--study", "velocity_tracking", "--episodes", "1", "--duration", "0.3"]
    assert evaluate.main([*argv, "--workers", "1", "--out", str(out)]) == 0
    return argv, out


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("study.json", "{", "study.json is damaged (Expecting property name"),
        ("study.json", "[]", "study.json is damaged ([])"),
        ("summary.json", "\x00", "summary.json is damaged"),
    ],
)
def test_a_broken_study_file_is_named_and_the_study_left_as_it_is(
    finished_study, tmp_path, refused, name, text, message
):
    argv, source = finished_study
    out = tmp_path / "velocity"
    shutil.copytree(source, out)
    (out / name).write_text(text)
    before = _snapshot(out)
    line = refused(evaluate, [*argv, "--workers", "1", "--out", out])
    assert f"{out / name}" in line and message in line, line
    assert _snapshot(out) == before


@pytest.mark.parametrize(
    "garble, message",
    [
        (lambda line: line[: len(line) // 2] + "\n", "fields, the header has"),
        (lambda line: line.replace("|", "#"), "is not its row's"),
        (lambda line: line.replace(",10000,", ",1x000,", 1), "seed '1x000' is not an integer"),
    ],
)
def test_a_torn_or_garbled_middle_row_of_episodes_csv_is_named_by_its_line(
    finished_study, tmp_path, refused, garble, message
):
    argv, source = finished_study
    out = tmp_path / "velocity"
    shutil.copytree(source, out)
    table = out / "episodes.csv"
    header, first, *rest = table.read_text().splitlines(keepends=True)
    table.write_text("".join([header, garble(first), *rest]))
    (out / "summary.json").unlink()  # so that the table is read again
    before = _snapshot(out)
    line = refused(evaluate, [*argv, "--episodes", "2", "--workers", "1", "--out", out])
    assert f"{table} line 2 is damaged" in line and message in line, line
    assert _snapshot(out) == before
