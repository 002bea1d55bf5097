"""What the programs write: never a shipped model or study, never over a device, one
writer per folder."""

import hashlib
import json
import os
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from drake_metaloco.programs import meta_train, simulate, train
from drake_metaloco.programs.artifacts import (
    OutputError,
    atomic_write_file,
    atomic_write_text,
    check_output_file,
    output_lock,
)
from drake_metaloco.studies import evaluate

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(
    folder.relative_to(ROOT)
    for pattern in ("models/learned/experts/*", "models/learned/meta/*", "results/*")
    for folder in ROOT.glob(pattern)
    if folder.is_dir()
)


def _digests(folders) -> dict[str, str]:
    return {
        str(path): hashlib.sha256(path.read_bytes()).hexdigest()
        for folder in folders
        for path in sorted((ROOT / folder).rglob("*"))
        if path.is_file()
    }


def _git_status() -> str:
    """What git sees changed in the shipped folders (empty outside a checkout)."""
    folders = [str(folder) for folder in SHIPPED]
    status = subprocess.run(
        ["git", "status", "--porcelain", "--", *folders], cwd=ROOT, capture_output=True, text=True
    )
    return status.stdout


class _WouldRunError(Exception):
    """Raised where a study would run episodes: missing ones may legitimately run."""


def test_no_command_pointed_at_a_shipped_folder_changes_it(monkeypatch, capsys, refused):
    assert len(SHIPPED) >= 10, SHIPPED
    before, status_before = _digests(SHIPPED), _git_status()
    monkeypatch.chdir(ROOT)  # results/STUDY is the default --out from the repository root

    def no_episodes(tasks, **options):
        if tasks:
            raise _WouldRunError

    monkeypatch.setattr(evaluate, "run_tasks", no_episodes)
    for folder in SHIPPED:
        recipe = ["--recipe", folder / "recipe.yaml"] if (folder / "recipe.yaml").is_file() else []
        is_study = (folder / "study.json").is_file()
        assert str(folder) in refused(train, ["--out", folder])
        if (folder / "expert.json").is_file():
            line = refused(train, [*recipe, "--out", folder])
            assert "no resumable run" in line and "init_from" in line
        line = refused(meta_train, ["--set", "experts=[a]", "--out", folder])
        assert str(folder) in line
        if (folder / "meta.json").is_file():
            assert "choose a new --out" in refused(meta_train, [*recipe, "--out", folder])
        if not is_study:
            line = refused(evaluate, ["--study", "expert", "--out", folder])
            # A model, or a benchmark's report (results/learning_speed, results/peers).
            assert f"--out {folder} lies in" in line and "which the project ships" in line
            continue
        options = json.loads((folder / "study.json").read_text())
        other = "expert" if options["study"] != "expert" else "planners"
        assert f"--out {folder} lies in results/" in refused(
            evaluate, ["--study", other, "--out", folder]
        )
        # The same study with its own options continues it: with nothing to run, nothing
        # is written (the shipped summary once went from 60 episodes to 0).
        argv = ["--study", options["study"], "--episodes", str(options["episodes"])]
        argv += ["--seed", str(options["seed"])]
        if options["duration_s"] is not None:
            argv += ["--duration", str(options["duration_s"])]
        default = evaluate.default_output(
            options["study"],
            options["episodes"],
            options["seed"],
            options["duration_s"],
            evaluate.get_study(options["study"]).default_episodes,
        )
        if folder != default:  # else a folder of its own: results/pushes-episodes20 once
            argv += ["--out", str(folder)]
        try:
            assert evaluate.main(argv) == 0
            assert "nothing new ran" in capsys.readouterr().err
        except _WouldRunError:
            print(f"{folder}: episodes missing", file=sys.__stderr__)
    assert _digests(SHIPPED) == before
    assert _git_status() == status_before


def test_a_finished_model_of_ones_own_is_refused_too_and_a_resumable_run_is_not(tmp_path, refused):
    expert = tmp_path / "expert"
    expert.mkdir()
    (expert / "expert.json").write_text("{}")
    line = refused(train, ["--out", expert])
    assert f"{expert} holds a finished model (expert.json)" in line
    assert f"--set init_from={expert}" in line
    refused(meta_train, ["--set", "experts=[default]", "--out", expert])
    # A checkpoint makes it a run of the train command: continued, not refused as finished.
    (expert / "checkpoint.pt").write_bytes(b"not a checkpoint")
    (expert / "recipe.yaml").write_text("condition: default\n")
    assert "cannot read checkpoint" in refused(train, ["--out", expert])
    study = tmp_path / "study"
    study.mkdir()
    (study / "summary.json").write_text("{}")
    assert "holds a finished study" in refused(train, ["--out", study])


def test_an_out_that_is_a_file_or_below_one_is_refused(tmp_path, refused):
    file = tmp_path / "file"
    file.write_text("mine")
    for program, argv in (
        (train, []),
        (meta_train, ["--set", "experts=[default]"]),
        (evaluate, ["--study", "expert"]),
    ):
        assert "is a file, not a folder" in refused(program, [*argv, "--out", file])
        line = refused(program, [*argv, "--out", file / "below"])
        assert f"its folder {file} is a file" in line
    assert file.read_text() == "mine"


# Writes over what is not a regular file ----------------------------------------------


def test_a_fifo_is_written_to_and_never_replaced(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_text()))
    reader.start()
    atomic_write_text(fifo, "metrics\n")
    reader.join(timeout=10)
    assert received == ["metrics\n"]
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    with pytest.raises(OutputError, match="not a regular file"):
        atomic_write_file(fifo, lambda path: path.write_bytes(b"model"))
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def _device(tmp_path, name: str, minor: int) -> Path:
    """A character device of our own (1, minor: 3 null, 7 full): never the system's."""
    path = tmp_path / name
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except PermissionError:
        pytest.skip("creating a device node needs CAP_MKNOD")
    return path


def test_a_device_is_written_to_and_never_replaced(tmp_path):
    null = _device(tmp_path, "null", 3)
    atomic_write_text(null, "gone\n")
    assert stat.S_ISCHR(os.stat(null).st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    full = _device(tmp_path, "full", 7)
    with pytest.raises(OutputError, match=f"cannot write {full}: No space left on device"):
        atomic_write_text(full, "x\n")
    assert stat.S_ISCHR(os.stat(full).st_mode)


def test_a_directory_or_a_file_as_folder_is_refused_before_any_work(tmp_path):
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(OutputError, match="it is a directory"):
        check_output_file(folder, "--output")
    with pytest.raises(OutputError, match=f"cannot write {folder}"):
        atomic_write_text(folder, "x")
    assert folder.is_dir()
    file = tmp_path / "file"
    file.write_text("mine")
    with pytest.raises(OutputError, match=f"{file} is a file, not a folder"):
        check_output_file(file / "metrics.json", "--metrics-json")
    assert file.read_text() == "mine"


def test_simulate_refuses_bad_outputs_at_start_and_reports_a_failed_write(tmp_path, refused):
    file = tmp_path / "file"
    file.write_text("mine")
    quick = ["--controller", "stand", "--duration", "0.02"]
    for argv in (["--output", tmp_path], ["--no-replay", "--metrics-json", file / "m.json"]):
        line = refused(simulate, [*quick, *argv])
        assert "cannot write" in line and str(argv[-1]) in line
    full = _device(tmp_path, "full", 7)
    line = refused(simulate, [*quick, "--no-replay", "--metrics-json", full])
    assert f"cannot write {full}: No space left on device" in line
    assert stat.S_ISCHR(os.stat(full).st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


# One writer per folder -------------------------------------------------------------------

HOLD = """
import sys, time
from pathlib import Path
from drake_metaloco.programs.artifacts import output_lock
with output_lock(Path(sys.argv[1])):
    print("held", flush=True)
    time.sleep(120)
"""


def test_a_second_writer_is_refused_naming_the_holder_and_a_killed_one_leaves_no_lock(
    tmp_path, refused
):
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        for program, argv in (
            (train, []),
            (meta_train, ["--set", "experts=[default]"]),
            (evaluate, ["--study", "expert", "--episodes", "1"]),
        ):
            line = refused(program, [*argv, "--out", out])
            assert f"{out} is being written by process {holder.pid}" in line
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (out / ".writer.lock").is_file()  # left by the kill, with the dead pid
    with output_lock(out):
        assert (out / ".writer.lock").read_text().strip() == str(os.getpid())
    assert not (out / ".writer.lock").exists()


def test_a_killed_writer_does_not_stop_the_next_run(tmp_path):
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    assert holder.stdout.readline().strip() == "held"
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    tiny = ["episodes=0", "random_episodes=1", "episode_duration_s=0.05"]
    assert train.main([item for s in tiny for item in ("--set", s)] + ["--out", str(out)]) == 0
    assert (out / "expert.json").is_file() and not (out / ".writer.lock").exists()
