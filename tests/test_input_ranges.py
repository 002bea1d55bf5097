"""Every number that comes in is finite and in range: exit 2, one line naming the field."""

import subprocess
import sys

import pytest

CASES = [
    ("friction: {times_s: [0.0], values: [.nan]}", "friction values"),
    ("friction: {times_s: [0.0], values: [.inf]}", "friction values"),
    ("pushes: [{start_s: 0.0, duration_s: 0.2, force_N: [0.0, .nan, 0.0]}]", "push force_N"),
    ("pushes: [{start_s: 0.0, duration_s: 0.2, force_N: [0.0, 1.0e9, 0.0]}]", "push force_N"),
    ("amputations: [{leg: front_left, start_s: .nan}]", "amputation start_s"),
    ("amputations: [{leg: front_left, random_start_s: [3.0, 1.0]}]", "random_start_s"),
    ("amputations: [{leg: front_left, random_start_s: [1.0]}]", "random_start_s"),
    ("command: {times_s: [0.0], values: [.inf]}", "command velocity"),
    ("duration_s: .inf", "duration_s"),
    ("motor_faults: [{joint: front_left_knee, angle_rad: .nan}]", "blocked angle"),
]


def _run(command: str, *flags: str) -> subprocess.CompletedProcess:
    """`python -m drake_metaloco.COMMAND FLAGS...`, as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", f"drake_metaloco.{command}", *flags],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize("text,field", CASES)
def test_non_finite_or_absurd_scenario_numbers_are_refused(text, field, tmp_path):
    result = _run(
        "simulate",
        "--controller",
        "stand",
        "--scenario-text",
        text,
        "--output",
        str(tmp_path / "replay.html"),
    )
    assert result.returncode == 2, result.stderr
    assert field in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    "flags,message",
    [
        (["--scenario-text", ""], "--scenario-text is empty"),
        (["--seed", "9007199254740992"], "seed must be an integer"),
        (["--seed", "-1", "--scenario", "random_velocity"], "seed must be an integer"),
    ],
)
def test_empty_text_and_out_of_range_seeds_are_refused(flags, message):
    result = _run("simulate", "--controller", "stand", "--no-replay", *flags)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("target", ["file_as_parent", "directory"])
def test_unwritable_outputs_are_refused_before_the_work(target, tmp_path):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a folder")
    output = blocker / "replay.html" if target == "file_as_parent" else tmp_path
    result = _run(
        "simulate",
        "--controller",
        "stand",
        "--duration",
        "5",
        "--output",
        str(output),
        "--metrics-json",
        str(tmp_path / "metrics.json"),
    )
    assert result.returncode == 2
    assert "cannot write --output" in result.stderr and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker"]  # nothing left behind


def test_unknown_reward_options_list_the_valid_ones(tmp_path):
    result = _run(
        "train", "--set", "mpc.reward_options={no_such_key: 1}", "--out", str(tmp_path / "run")
    )
    assert result.returncode == 2
    assert "no_such_key" in result.stderr and "velocity_scale" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "run").exists()


BOMB = (
    "{"
    + ", ".join(
        ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
        + [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    )
    + "}"
)


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--scenario-text", BOMB], "(the YAML alias-expansion limit)"),
        (["--scenario-text", "[" * 20_000 + "]" * 20_000], "(the YAML nesting limit)"),
        (["--threads", "100000"], "--threads must be in [1, "),
        (["--controller", "expert:default?horizon=1000000000"], "horizon must be in [1, 1000]"),
    ],
)
def test_input_that_would_cost_without_bound_is_refused_as_a_user_meets_it(flags, message):
    result = _run("simulate", "--controller", "stand", "--no-replay", *flags)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
