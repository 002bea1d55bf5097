"""benchmarks/gym_speed.py: the environment's steps per second, and its report."""

import pytest

pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")


def test_the_report_gives_the_steps_per_second(tmp_path, run_benchmark):
    done = run_benchmark(
        "gym_speed", "--steps", "60", "--repeats", "2", "--out", str(tmp_path), timeout=300
    )
    assert done.returncode == 0, done.stderr
    report = (tmp_path / "report.md").read_text()
    assert report == done.stdout
    assert "median of 2 runs of 60 steps" in report and "steps/s" in report


def test_a_count_below_one_is_refused_and_nothing_is_written(tmp_path, run_benchmark):
    refused = run_benchmark("gym_speed", "--steps", "0", "--out", str(tmp_path / "out"))
    assert refused.returncode == 2 and "--steps" in refused.stderr
    assert "Traceback" not in refused.stderr and not (tmp_path / "out").exists()
