"""Ctrl-C at any moment is one line and exit 130: while torch and pydrake load too.

Each test waits for what the program says before it sends Ctrl-C: `python -X importtime`
writes a line on stderr as each module is imported, so the signal lands while the
program is still loading the ones after it (no fixed sleep)."""

import re
import signal
import subprocess
import sys

import pytest


def _interrupt_after_import(command: list[str], module: str, cwd) -> tuple[int, list[str]]:
    """Runs `python -X importtime -m COMMAND`, sends Ctrl-C once `module` is imported;
    its exit code and the stderr lines that are not import times."""
    process = subprocess.Popen(
        [sys.executable, "-X", "importtime", "-m", *command],
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        # Ctrl-C's default back: see test_simulate.default_ctrl_c.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    lines = []
    for line in process.stderr:
        lines.append(line)
        if line.startswith("import time:") and line.rsplit("|", 1)[-1].strip() == module:
            process.send_signal(signal.SIGINT)
            break
    else:
        pytest.fail(f"{module} was never imported: {''.join(lines[-20:])}")
    lines += process.stderr.readlines()
    process.wait(timeout=120)
    said = [line.rstrip("\n") for line in lines if not line.startswith("import time:")]
    return process.returncode, [line for line in said if line.strip()]


STARTING = ["interrupted: stopped while starting; nothing written"]


@pytest.mark.parametrize(
    "command, module",
    [
        (["drake_metaloco.simulate", "--controller", "stand", "--no-replay"], "torch._C"),
        (["drake_metaloco.simulate", "--no-replay"], "pydrake.systems.framework"),
        (["drake_metaloco", "train", "--out", "run"], "pydrake.multibody.plant"),
        (["drake_metaloco.meta_train", "--set", "experts=[default]", "--out", "m"], "torch"),
        (["drake_metaloco.evaluate", "--study", "expert", "--out", "s"], "torch._C"),
        (["drake_metaloco.stance", "--leg", "front_left"], "pydrake.geometry"),
    ],
)
def test_ctrl_c_while_a_program_loads_is_one_line_and_exit_130(tmp_path, command, module):
    code, said = _interrupt_after_import(command, module, tmp_path)
    assert (code, said) == (130, STARTING)
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_as_the_episode_starts_is_the_programs_own_line(tmp_path):
    # The stand controller's module is imported as the controller is made: the run begins.
    command = ["drake_metaloco.simulate", "--controller", "stand", "--duration", "600"]
    command += ["--output", "replay.html", "--metrics-json", "metrics.json"]
    code, said = _interrupt_after_import(
        command, "drake_metaloco.blocks.controllers.simple", tmp_path
    )
    assert (code, said) == (130, ["interrupted: no replay or metrics written"])
    assert list(tmp_path.iterdir()) == []


def _study_in_workers(tmp_path) -> subprocess.Popen:
    """`evaluate` of 6 episodes on 2 worker processes, its own process group, once its
    progress bar counts the first episode (written to episodes.csv just before)."""
    command = [sys.executable, "-m", "drake_metaloco.evaluate", "--study", "velocity_tracking"]
    command += ["--episodes", "3", "--duration", "2", "--workers", "2", "--out", "out"]
    process = subprocess.Popen(
        command,
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,  # tqdm's "\r" redraws read as lines
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    said = []
    for line in process.stderr:
        said.append(line)
        if " 1/6 " in line:
            assert (tmp_path / "out" / "episodes.csv").is_file()
            return process
    pytest.fail(f"no episode finished: {''.join(said)[-3000:]}")


def test_killed_study_workers_end_without_a_traceback(tmp_path):
    import os

    process = _study_in_workers(tmp_path)
    os.kill(process.pid, signal.SIGKILL)
    # The output ends once every worker has ended: they hold the pipe.
    try:
        _, stderr = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)  # its workers: their own process group
        pytest.fail("the workers outlived their main process (they wait for tasks for ever)")
    assert "Traceback" not in stderr and "BrokenPipe" not in stderr, stderr[-3000:]


def test_ctrl_c_of_a_study_in_workers_is_one_line(tmp_path):
    import os

    process = _study_in_workers(tmp_path)
    os.killpg(process.pid, signal.SIGINT)  # as a terminal sends it: to every process
    stderr = process.stderr.read()
    assert process.wait(timeout=10) == 130
    said = [line for line in stderr.splitlines() if line.strip() and "%|" not in line]  # no bars
    assert len(said) == 1, stderr[-3000:]
    # The line says how many episodes the file holds, and it holds them.
    done = re.fullmatch(
        r"interrupted: out/episodes.csv holds (\d+) finished episode\(s\); the same command "
        "runs the rest",
        said[0],
    )
    assert done, said
    rows = (tmp_path / "out" / "episodes.csv").read_text().splitlines()[1:]
    assert len(rows) == int(done[1]) >= 1
