"""Inputs once refused by a traceback, now by one line and exit 2: a leg or a joint given
twice, bad plant_config values, names too long for a file, a read-only --out, a full disk
mid-training (resumable by the same command), a checkpoint without its recipe."""

import csv
import errno
import importlib.util
import os
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from drake_metaloco.blocks.plant import check_plant_config, default_plant_config
from drake_metaloco.programs import artifacts, meta_train, render_diagrams, simulate, train
from drake_metaloco.studies import evaluate

ROOT = Path(__file__).resolve().parents[2]
QUICK = ["--controller", "stand", "--duration", "0.1", "--no-replay"]
LONG = "a" * 300


def _scenario(refused, text: str) -> str:
    return refused(simulate, [*QUICK, "--scenario-text", text])


def test_a_leg_amputated_twice_or_a_joint_blocked_twice_is_refused(refused):
    line = _scenario(refused, "{amputations: [{leg: front_right}, {leg: front_right}]}")
    assert "amputations: leg front_right given more than once; each leg at most once" in line
    twice = "{joint: rear_left_knee, start_s: 1.0, end_s: 2.0}, {joint: rear_left_knee}"
    line = _scenario(refused, f"{{motor_faults: [{twice}]}}")
    assert "motor_faults: joint rear_left_knee given more than once" in line
    different = "{amputations: [{leg: front_right}, {leg: rear_left}]}"
    assert simulate.main([*QUICK, "--scenario-text", different]) == 0


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("discrete_contact_approximation: foo", "one of '', 'tamsi', 'sap', 'similar', 'lagged'"),
        ("contact_model: foo", "one of 'point', 'hydroelastic', 'hydroelastic_with_fallback'"),
        ("contact_surface_representation: foo", "one of 'triangle', 'polygon', got 'foo'"),
        ("penetration_allowance: -1", "penetration_allowance must be in (0, 1], got -1"),
        ("penetration_allowance: 0", "penetration_allowance must be in (0, 1], got 0"),
        ("penetration_allowance: .nan", "penetration_allowance must be in (0, 1], got nan"),
        ("stiction_tolerance: -1", "stiction_tolerance must be in (0, 10], got -1"),
        ("sap_near_rigid_threshold: -1", "sap_near_rigid_threshold must be in [0, 1000]"),
    ],
)
def test_a_bad_plant_config_value_is_refused_with_its_choices(refused, value, message):
    assert message in _scenario(refused, f"{{plant_config: {{{value}}}}}")


def test_every_plant_config_choice_is_accepted():
    config = default_plant_config()
    for contact_model in ("point", "hydroelastic", "hydroelastic_with_fallback"):
        config.contact_model = contact_model
        check_plant_config(config)


def test_a_name_too_long_for_a_file_is_refused(refused, tmp_path):
    assert f"no expert '{LONG}'" in refused(simulate, [*QUICK, "--controller", f"expert:{LONG}"])
    assert "no meta-trained model" in refused(simulate, [*QUICK, "--controller", f"meta:{LONG}"])
    for program, flag, extra in (
        (simulate, "--output", QUICK[:-1]),
        (simulate, "--metrics-json", QUICK),
        (train, "--out", []),
        (evaluate, "--out", ["--study", "expert"]),
    ):
        line = refused(program, [*extra, flag, tmp_path / LONG / "x"])
        assert "File name too long; choose another path" in line and "characters)" in line
    line = refused(train, ["--out", tmp_path / "run", "--set", f"init_from={LONG}"])
    assert f"no expert '{LONG}'" in line
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def read_only(tmp_path, monkeypatch):
    """A folder whose file system refuses every write (EROFS), as a read-only mount does
    (a mode bit would not stop root)."""
    folder = tmp_path / "read_only"
    folder.mkdir()

    def refusing(call):
        def refused(path, *args, **kwargs):
            if str(path).startswith(str(folder)):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
            return call(path, *args, **kwargs)

        return refused

    monkeypatch.setattr(os, "open", refusing(os.open))
    monkeypatch.setattr(os, "mkdir", refusing(os.mkdir))
    return folder


def _benchmark(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_read_only_out_is_refused_before_any_work(read_only, refused, monkeypatch):
    monkeypatch.setattr(evaluate, "run_tasks", lambda *a, **k: pytest.fail("episodes ran"))
    for out in (read_only, read_only / "new"):
        for program, extra in (
            (train, ["--set", "episodes=1"]),
            (meta_train, ["--set", "experts=[default]"]),
            (evaluate, ["--study", "expert", "--episodes", "1"]),
            (render_diagrams, []),
            (_benchmark("gym_speed"), ["--steps", "1", "--repeats", "1"]),
        ):
            line = refused(program, [*extra, "--out", out])
            assert f"cannot write --out {out}" in line and "Read-only file system" in line
    line = refused(simulate, [*QUICK, "--metrics-json", read_only / "m.json"])
    assert "cannot write --metrics-json" in line and "Read-only file system" in line
    assert list(read_only.iterdir()) == []


def _tiny(tmp_path) -> list[str]:
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(
        "episodes: 2\nrandom_episodes: 1\nepisode_duration_s: 0.2\nepochs_per_episode: 1\n"
        "mpc: {planner_options: {population: 8, iterations: 1, horizon: 2}}\n"
    )
    return ["--recipe", str(recipe), "--out", str(tmp_path / "run")]


@pytest.mark.parametrize("failure", ["OSError", "torch's RuntimeError"])
def test_a_full_disk_mid_training_is_one_line_and_the_same_command_continues(
    tmp_path, monkeypatch, capsys, failure
):
    argv = _tiny(tmp_path)
    save = torch.save

    def full_after_the_first_checkpoint(value, path, *args, **kwargs):
        if ".checkpoint.pt." in str(path) and (tmp_path / "run" / "checkpoint.pt").exists():
            if failure == "OSError":
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
            raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 3072")
        return save(value, path, *args, **kwargs)

    monkeypatch.setattr(torch, "save", full_after_the_first_checkpoint)
    # torch's writer names no errno: the free space tells a full disk (none left here).
    monkeypatch.setattr(artifacts.shutil, "disk_usage", lambda path: SimpleNamespace(free=0))
    assert train.main(argv) == 2
    err = capsys.readouterr().err  # the progress bar, then the one line
    line = err.strip().splitlines()[-1]
    assert line.startswith("error: cannot write ") and "Traceback" not in err
    assert "checkpoint.pt: No space left on device" in line
    assert "continues from its last checkpoint with the same command" in line
    with (tmp_path / "run" / "training_log.csv").open() as file:
        assert len(list(csv.DictReader(file))) == 1  # the first episode's checkpoint stands
    monkeypatch.setattr(torch, "save", save)
    assert train.main(argv) == 0  # the disk has room again
    with (tmp_path / "run" / "training_log.csv").open() as file:
        assert [row["episode"] for row in csv.DictReader(file)] == ["0", "1", "2"]
    assert not list((tmp_path / "run").glob(".*.pt.*"))  # no temporary file left


def test_a_checkpoint_without_its_recipe_is_refused_by_name(tmp_path, refused):
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"a checkpoint")
    line = refused(train, ["--out", run])
    assert f"{run} holds a checkpoint.pt but not its recipe (recipe.yaml)" in line
    assert "--recipe FILE" in line and "a new --out" in line
    assert (run / "checkpoint.pt").read_bytes() == b"a checkpoint"
