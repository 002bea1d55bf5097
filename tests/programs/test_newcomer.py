"""What a newcomer trips over first: `simulate … | head -1`, the summary of what the
controller recognised, and the Gymnasium environments by name."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest

from drake_metaloco.programs import simulate


@pytest.mark.parametrize(
    "argv",
    [
        ["--list"],
        ["--controller", "stand", "--duration", "0.1", "--no-replay"],
    ],
)
def test_a_closed_stdout_ends_the_program_quietly(tmp_path, argv):
    """`python -m drake_metaloco.simulate … | head -1`: the reader gone before the program
    writes (its end of the pipe closed at once), a quiet exit 141, no BrokenPipeError."""
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_metaloco.simulate", *argv],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # As a shell starts it: SIGPIPE's default is Python's to replace by the error.
        preexec_fn=lambda: signal.signal(signal.SIGPIPE, signal.SIG_DFL),
    )
    process.stdout.close()
    stderr = process.stderr.read()
    assert process.wait(timeout=120) == 141, stderr
    assert stderr == ""


def test_the_summary_says_which_leg_loss_the_controller_recognised(tmp_path, capsys):
    metrics = tmp_path / "m.json"
    argv = ["--scenario", "leg_loss_rear_left_at_start", "--duration", "0.5", "--no-replay"]
    argv += ["--controller", "any_leg?population=16&iterations=1", "--metrics-json", metrics]
    assert simulate.main([str(arg) for arg in argv]) == 0
    said = capsys.readouterr().out.splitlines()
    recognised = json.loads(metrics.read_text())
    assert recognised["lost_leg_detected"] == "rear_left"
    at_s = recognised["lost_leg_detected_at_s"]
    assert f"  leg loss recognised: rear_left at {at_s:.2f} s" in said


def test_the_summary_says_when_nothing_was_recognised_and_which_condition_was_likely():
    assert simulate._recognised({"lost_leg_detected": None, "lost_leg_detected_at_s": None}) == [
        "  leg loss recognised: none"
    ]
    shares = {"most_likely_condition_share": {"default": 0.25, "slippery": 0.75}}
    assert simulate._recognised(shares) == [
        "  most likely condition (share of the steps): slippery 75%, default 25%"
    ]
    assert simulate._recognised({"distance_m": 1.0}) == []
