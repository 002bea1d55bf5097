"""Ctrl-C at any moment of any program, as an adversary sends it: every program runs with
tiny settings and is interrupted after several delays (while it loads, works, writes);
each time it says one line, exits 130 (or has finished: 0), leaves no process behind,
every file its line says it wrote is there, and the same command then completes the
work (a study's report, a model's curve, a run's expert)."""

from __future__ import annotations

import concurrent.futures
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TINY_TRAIN = ["episodes=1", "random_episodes=1", "episode_duration_s=0.4", "epochs_per_episode=1"]
TINY_TRAIN += ["batch_size=32", "mpc.planner_options.population=16"]
TINY_TRAIN += ["mpc.planner_options.iterations=1", "mpc.planner_options.horizon=2"]
TINY_META = ["experts=[default, slippery]", "reptile.outer_iterations=20", "reptile.log_every=5"]

#: program: (its command with tiny settings, the files its rerun after an interrupt must
#: leave, the delays). A rerun of the others would only do the same work again.
PROGRAMS: dict[str, tuple[list[str], list[str], list[float]]] = {
    "simulate": (
        ["simulate", "--duration", "3", "--output", "r.html", "--metrics-json", "m.json"],
        [],
        [0.5, 2.5],
    ),
    "train": (
        ["train", *(item for value in TINY_TRAIN for item in ("--set", value)), "--out", "run"],
        ["run/expert.json", "run/learning_curve.png"],
        [1.5, 3.5],
    ),
    "meta_train": (
        ["meta_train", *(item for value in TINY_META for item in ("--set", value)), "--out", "m"],
        ["m/meta.json", "m/meta_model.pt", "m/meta_learning_curve.png"],
        [1.0, 3.0],
    ),
    "evaluate": (
        ["evaluate", "--study", "velocity_tracking", "--episodes", "1", "--duration", "0.5"],
        ["s/report.md", "s/summary.json"],
        [0.8, 2.0],
    ),
    "stance": (["stance", "--leg", "front_left"], [], [0.3]),
    "render_diagrams": (["render_diagrams", "--out", "d"], [], [2.0]),
}
PROGRAMS["evaluate"][0].extend(["--workers", "2", "--out", "s"])


def _run(command: list[str], cwd: Path, delay: float | None) -> tuple[int, list[str]]:
    """`python -m drake_metaloco COMMAND` in its own process group, sent Ctrl-C (to the
    group, as a terminal sends it) after `delay` s; its exit code and stderr lines but
    the progress bars'. Fails if a process of the group outlives it."""
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_metaloco", *command],
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # Ctrl-C's default back: see test_simulate.default_ctrl_c.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    if delay is not None:
        try:
            process.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    deadline = time.monotonic() + 5
    while True:  # its workers: gone with it, not running the study on
        try:
            os.killpg(process.pid, 0)
        except ProcessLookupError:
            break
        if time.monotonic() > deadline:
            os.killpg(process.pid, signal.SIGKILL)
            pytest.fail(f"{command[0]} left processes running after its exit")
        time.sleep(0.1)
    lines = [line.strip() for line in stderr.replace("\r", "\n").splitlines()]
    return process.returncode, [line for line in lines if line and "%|" not in line]


def _claimed_files(line: str, cwd: Path) -> None:
    """Asserts that what the interrupted program's `line` says it wrote is there."""
    if wrote := re.search(r"wrote (.+) whole", line):
        for name in re.sub(r" and \d+ more$", "", wrote[1]).split(", "):
            assert (cwd / name).is_file(), (line, name)
    if episodes := re.search(r"(\S+) holds (\d+) finished episode", line):
        rows = (cwd / episodes[1]).read_text().splitlines()[1:]
        assert len(rows) == int(episodes[2]), line
    if model := re.search(r"the model was written whole in (\S+)", line):
        for name in ("meta.json", "meta_model.pt", "meta_learning_curve.png", "recipe.yaml"):
            assert (cwd / model[1] / name).is_file(), (line, name)
    if re.search(r"no model written in (\S+)", line):
        assert not (cwd / "m" / "meta.json").exists(), line


def _interrupted_then_rerun(program: str, delay: float, root: Path) -> None:
    command, finished, _ = PROGRAMS[program]
    cwd = root / f"{program}-{delay:g}"
    cwd.mkdir()
    code, said = _run(command, cwd, delay)
    case = f"{program} after {delay:g} s"
    assert not any("Traceback" in line or "Exception ignored" in line for line in said), (
        case,
        said,
    )
    if code == 0:  # it had finished
        assert all((cwd / name).is_file() for name in finished), case
        return
    one_line = len(said) == 1 and said[0].startswith("interrupted: ")
    assert code == 130 and one_line, (case, code, said)
    _claimed_files(said[0], cwd)
    if not finished:
        return
    code, said = _run(command, cwd, None)  # the same command: it completes the work
    refused_as_finished = code == 2 and "holds a finished model" in " ".join(said)
    assert code == 0 or refused_as_finished, (case, "rerun", code, said)
    missing = [name for name in finished if not (cwd / name).is_file()]
    assert not missing, (case, "rerun", missing)


def test_ctrl_c_at_any_moment_is_one_line_exit_130_and_what_it_says_is_true(tmp_path):
    cases = [(program, delay) for program, (*_, delays) in PROGRAMS.items() for delay in delays]
    assert len(cases) == 10
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        futures = [pool.submit(_interrupted_then_rerun, *case, tmp_path) for case in cases]
        for future in futures:
            future.result()


def test_ctrl_c_as_meta_training_writes_its_model_says_what_was_written(tmp_path):
    """The moment the adversary found: Ctrl-C once Reptile's last iteration is done, as the
    model, its log and its curve are written."""
    command, finished, _ = PROGRAMS["meta_train"]
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_metaloco", *command],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    said = b""
    while b"20/20" not in said:
        chunk = process.stderr.read1(4096)
        assert chunk, said.decode()[-2000:]
        said += chunk
    os.killpg(process.pid, signal.SIGINT)
    said += process.stderr.read()
    assert process.wait(timeout=60) == 130
    lines = [line for line in said.decode().replace("\r", "\n").splitlines() if "%|" not in line]
    lines = [line for line in lines if line.strip()]
    assert len(lines) == 1 and re.fullmatch(
        r"interrupted: (the model was written whole in m before the interrupt took effect|"
        r"no model written in m \(it is written at the end\))",
        lines[0],
    ), lines
    _claimed_files(lines[0], tmp_path)
    written = "written whole" in lines[0]
    assert all((tmp_path / name).is_file() == written for name in finished), lines


def test_a_rerun_plots_the_curve_a_kill_left_out_and_refuses_another_recipe(tmp_path):
    from drake_metaloco.programs import meta_train

    argv = [item for value in TINY_META for item in ("--set", value)]
    out = tmp_path / "m"
    assert meta_train.main([*argv, "--out", str(out)]) == 0
    curve = out / "meta_learning_curve.png"
    model = (out / "meta_model.pt").read_bytes()
    curve.unlink()  # as a kill during the plot leaves it
    other = [*argv, "--set", "reptile.seed=7"]
    assert meta_train.main([*other, "--out", str(out)]) == 2  # not this recipe's model
    assert not curve.exists()
    assert meta_train.main([*argv, "--out", str(out)]) == 0
    assert curve.is_file() and (out / "meta_model.pt").read_bytes() == model
    assert meta_train.main([*argv, "--out", str(out)]) == 2  # whole: a finished model
