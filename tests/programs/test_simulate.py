"""The simulate command, run as a user runs it."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from drake_metaloco.scenario import scenario_names


def simulate(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "drake_metaloco.programs.simulate", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_help_and_list(tmp_path):
    assert simulate("--help", cwd=tmp_path).returncode == 0
    listed = simulate("--list", cwd=tmp_path)
    assert listed.returncode == 0
    assert [line.split()[0] for line in listed.stdout.splitlines()] == scenario_names()


def test_every_scenario_runs_for_a_fraction_of_a_second(tmp_path):
    # One process for all scenarios keeps this fast; each is a real CLI run.
    code = (
        "import sys\nfrom drake_metaloco.programs.simulate import main\n"
        "for name in sys.argv[1:]:\n"
        "    rc = main(['--scenario', name, '--controller', 'random', '--duration', '0.2',"
        " '--output', name + '.html', '--metrics-json', name + '.json'])\n"
        "    assert rc == 0, name\n"
    )
    names = scenario_names()
    result = subprocess.run(
        [sys.executable, "-c", code, *names],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    for name in names:
        metrics = json.loads((tmp_path / f"{name}.json").read_text())
        assert metrics["scenario"] == name and metrics["duration_s"] == pytest.approx(0.2)
        html = (tmp_path / f"{name}.html").read_text()
        assert html.startswith("<") and "meshcat" in html.lower()


def test_metrics_json_has_the_documented_keys(tmp_path):
    result = simulate(
        "--scenario",
        "default",
        "--controller",
        "stand",
        "--duration",
        "0.5",
        "--no-replay",
        "--metrics-json",
        "m.json",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    metrics = json.loads((tmp_path / "m.json").read_text())
    for key in [
        "scenario",
        "controller",
        "seed",
        "duration_s",
        "distance_m",
        "lateral_drift_m",
        "fell",
        "fell_at_s",
        "mean_forward_velocity_mps",
        "max_abs_roll_rad",
        "max_abs_pitch_rad",
        "desired_joint_jerk_rms",
        "wall_time_s",
        "realtime_factor",
    ]:
        assert key in metrics
    assert metrics["fell"] is False and metrics["fell_at_s"] is None
    assert "distance" in result.stdout


#: 80 N from the side for 0.3 s from 0.2 s: the standing robot is thrown onto its side.
SIDE_BLOW = "pushes: [{start_s: 0.2, duration_s: 0.3, force_N: [0.0, 80.0, 0.0]}]"


def test_an_episode_ends_at_a_fall_unless_continue_after_fall(tmp_path):
    from drake_metaloco.programs.simulate import main

    def run(*flags):
        argv = ["--controller", "stand", "--scenario-text", SIDE_BLOW, "--duration", "1"]
        argv += ["--no-replay", "--metrics-json", str(tmp_path / "m.json"), *flags]
        assert main(argv) == 0
        return json.loads((tmp_path / "m.json").read_text())

    ended = run()
    assert ended["fell"] and 0.2 < ended["fell_at_s"] < 0.6
    assert ended["duration_s"] == pytest.approx(ended["fell_at_s"])
    went_on = run("--continue-after-fall")
    assert went_on["fell"] and went_on["fell_at_s"] == ended["fell_at_s"]
    assert went_on["duration_s"] == pytest.approx(1.0)
    # It went on simulating: rolled far past the fall's tilt (π/4), onto its side.
    assert went_on["max_abs_roll_rad"] > 1.2 > ended["max_abs_roll_rad"]


def test_a_diverged_simulation_exits_3_with_one_line_and_its_metrics(tmp_path):
    # 100 N up on a 2.3 kg robot, never ending: the base passes the divergence speed
    # (50 m/s) after about 1.5 s.
    rocket = "pushes: [{start_s: 0.0, duration_s: 10.0, force_N: [0.0, 0.0, 100.0]}]"
    result = simulate(
        *("--controller", "stand", "--scenario-text", rocket, "--duration", "3"),
        *("--continue-after-fall", "--no-replay", "--metrics-json", "m.json"),
        cwd=tmp_path,
    )
    assert result.returncode == 3, result.stderr
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["diverged"] is True and 1.0 < metrics["diverged_at_s"] < 3.0
    assert result.stderr.strip().splitlines() == [
        f"error: the simulation diverged at {metrics['diverged_at_s']:.2f} s; the metrics "
        "stop at the last sound state"
    ]
    assert metrics["duration_s"] < metrics["diverged_at_s"]  # the last sound state
    assert "distance" in result.stdout  # the summary, as for any run


def test_default_replay_path_is_printed_and_written(tmp_path):
    result = simulate("--controller", "stand", "--duration", "0.1", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    (replay,) = (tmp_path / "outputs").glob("*.html")
    assert str(replay.relative_to(tmp_path)) in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "moon"], "valid scenarios: default, slippery"),
        (["--controller", "dance"], "valid controllers: stand, random"),
        (["--scenario-text", "friction: {values: [-0.1]}"], "friction must be non-negative"),
        (["--scenario-text", "motor_faults: [{joint: tail}]"], "valid joints: front_left_hip"),
        (["--scenario-text", "amputations: [{leg: middle}]"], "valid legs: front_left"),
        (["--scenario-text", "friction: [0.3"], "invalid scenario"),
        (["--scenario-text", "frictoin: {values: [0.3]}"], "unknown field 'frictoin'"),
        (["--duration", "-1"], "must be positive"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_replay(tmp_path, args, message):
    result = simulate(*args, "--output", "replay.html", cwd=tmp_path)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not list(tmp_path.rglob("*.html"))


def test_malformed_scenario_file_exits_2(tmp_path):
    (tmp_path / "bad.yaml").write_text("default: {friction: [\n")
    result = simulate("--scenario-file", "bad.yaml", cwd=tmp_path)
    assert result.returncode == 2 and "malformed YAML" in result.stderr
    assert "Traceback" not in result.stderr


def test_scenario_file_of_ones_own(tmp_path):
    (tmp_path / "mine.yaml").write_text("icy:\n  description: Ice.\n  friction: {values: [0.05]}\n")
    listed = simulate("--scenario-file", "mine.yaml", "--list", cwd=tmp_path)
    assert listed.stdout.split()[0] == "icy"
    result = simulate(
        "--scenario-file",
        "mine.yaml",
        "--scenario",
        "icy",
        "--duration",
        "0.1",
        "--controller",
        "stand",
        "--no-replay",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr


def test_every_scenario_controller_is_shipped():
    from drake_metaloco.blocks.controllers import make_controller
    from drake_metaloco.scenario import load_scenario

    named = {name: load_scenario(name).controller for name in scenario_names()}
    assert named["amputation"] == "expert:amputation"  # the default expert falls on three legs
    assert named["amputation_rear_left"] == "expert:amputation_rear_left"
    for controller in filter(None, named.values()):
        make_controller(controller)


def test_scenario_controller_is_the_default_and_the_flag_overrides_it(tmp_path):
    (tmp_path / "mine.yaml").write_text("still:\n  controller: stand\n")
    common = ["--scenario-file", "mine.yaml", "--scenario", "still", "--duration", "0.1"]
    own = simulate(*common, "--no-replay", "--metrics-json", "own.json", cwd=tmp_path)
    assert own.returncode == 0, own.stderr
    assert json.loads((tmp_path / "own.json").read_text())["controller"] == "stand"
    chosen = simulate(*common, "--controller", "random", "--metrics-json", "r.json", cwd=tmp_path)
    assert chosen.returncode == 0, chosen.stderr
    assert json.loads((tmp_path / "r.json").read_text())["controller"] == "random"
    assert [p.name for p in (tmp_path / "outputs").glob("still_random_0.1s_*.html")]
    broken = simulate(*common, "--scenario-text", "{controller: 'expert:nope'}", cwd=tmp_path)
    assert broken.returncode == 2 and "nope" in broken.stderr
    assert "Traceback" not in broken.stderr


def test_two_runs_with_one_seed_give_the_same_metrics(tmp_path):
    from drake_metaloco.programs.simulate import run
    from drake_metaloco.scenario import load_scenario

    def metrics(seed):
        values = run(
            scenario=load_scenario("random_velocity"),
            scenario_name="random_velocity",
            controller="random",
            duration_s=1.0,
            seed=seed,
        )
        return {k: v for k, v in values.items() if k not in ("wall_time_s", "realtime_factor")}

    assert metrics(5) == metrics(5)
    assert metrics(5) != metrics(6)


@pytest.mark.parametrize("threads", [None, 2])
def test_simulate_applies_the_threading_rule(threads, tmp_path):
    import torch

    from drake_metaloco.blocks.controllers import DEFAULT_TORCH_THREADS
    from drake_metaloco.programs import simulate

    torch.set_num_threads(3)
    flags = [] if threads is None else ["--threads", str(threads)]
    argv = ["--controller", "stand", "--duration", "0.04", "--no-replay", *flags]
    try:
        assert simulate.main(argv) == 0
        assert torch.get_num_threads() == (threads or DEFAULT_TORCH_THREADS)
    finally:
        torch.set_num_threads(1)


def default_ctrl_c() -> None:
    """In the child: Ctrl-C's default action back, in case the tests run in the background
    of a non-interactive shell, which starts them with SIGINT ignored (Python then never
    raises KeyboardInterrupt)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_one_entry_point_runs_every_program_and_names_them():
    run = [sys.executable, "-m", "drake_metaloco"]
    listed = subprocess.run([*run, "simulate", "--list"], capture_output=True, text=True)
    assert listed.returncode == 0 and "amputation" in listed.stdout
    wrong = subprocess.run([*run, "simulat"], capture_output=True, text=True)
    assert wrong.returncode == 2 and "Traceback" not in wrong.stderr
    assert "unknown command 'simulat'" in wrong.stderr and "meta_train" in wrong.stderr


def test_runs_with_other_options_get_replays_of_their_own():
    from drake_metaloco.programs.simulate import default_replay_path

    plain = default_replay_path("default", "expert:default")
    assert plain == Path("outputs/default_expert_default.html")
    others = {
        default_replay_path("default", "expert:default", seed=3),
        default_replay_path("default", "expert:default", duration_s=2.0),
        default_replay_path("default", "expert:default", scenario_text="{duration_s: 2.0}"),
        default_replay_path("default", "expert:default", scenario_text="{duration_s: 3.0}"),
        default_replay_path("default", "meta:x?inner_steps=0"),
    }
    assert len(others) == 5 and plain not in others


def test_the_summary_shows_the_overrides_applied(capsys):
    from drake_metaloco.programs import simulate

    argv = [
        "--scenario",
        "default",
        "--scenario-text",
        "{friction: {values: [0.3]}}",
        "--controller",
        "expert:default?population=16&iterations=1",
        "--duration",
        "0.1",
        "--no-replay",
    ]
    assert simulate.main(argv) == 0
    summary = capsys.readouterr().out.splitlines()
    assert summary[1] == (
        "  overrides: scenario text {friction: {values: [0.3]}}; controller options "
        "population=16, iterations=1; duration 0.1 s (the scenario's: 10 s)"
    )
    assert simulate.main(["--controller", "stand", "--duration", "0.04", "--no-replay"]) == 0
    summary = capsys.readouterr().out.splitlines()
    assert summary[1] == (
        "  overrides: controller stand (the scenario's: expert:default); "
        "duration 0.04 s (the scenario's: 10 s)"
    )
