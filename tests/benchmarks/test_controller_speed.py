"""benchmarks/controller_speed.py: each controller's MPC step and real-time factor, idle and
busy, and its report."""


def test_the_report_gives_each_controllers_step_and_real_time_factor(tmp_path, run_benchmark):
    done = run_benchmark(
        "controller_speed",
        *("--controllers", "stand", "expert:default?population=20&horizon=4"),
        *("--seconds", "0.1", "--repeats", "2", "--out", str(tmp_path)),
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    report = (tmp_path / "report.md").read_text()
    assert report == done.stdout
    stand, expert = (line for line in report.splitlines() if line.startswith("| `"))
    assert stand.startswith("| `stand` | default | — |")  # no MPC to time
    assert expert.count(" ms |") == 2 and expert.count("× |") == 2
    assert "2 times (medians)" in report


def test_bad_input_is_refused_and_nothing_is_written(tmp_path, run_benchmark):
    out = tmp_path / "out"
    for argv, message in (
        (("--seconds", "0"), "--seconds must be positive"),
        (("--repeats", "0"), "--repeats must be at least 1"),
        (("--controllers", "walk", "--seconds", "0.1"), "unknown controller 'walk'"),
    ):
        refused = run_benchmark("controller_speed", *argv, "--out", str(out))
        assert refused.returncode == 2 and message in refused.stderr, refused.stderr
        assert "Traceback" not in refused.stderr and not out.exists()
