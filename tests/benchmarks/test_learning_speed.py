"""benchmarks/learning_speed.py end to end on a tiny recipe, and its reading of a log."""

import csv
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_training_stops_at_the_first_episode_whose_trailing_mean_reaches_the_target(
    tmp_path, run_benchmark
):
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(
        "condition: default\nepisodes: 5\nrandom_episodes: 1\nepisode_duration_s: 0.2\n"
        "mpc: {planner: icem, planner_options: {population: 8, iterations: 1, horizon: 2}}\n"
    )
    # Any distance beats -100 m: the trailing mean of 2 episodes reaches it at the second.
    result = run_benchmark(
        "learning_speed",
        "--recipe",
        str(recipe),
        "--seeds",
        "3",
        "--window",
        "2",
        "--target",
        "-100",
        "--out",
        str(tmp_path / "out"),
    )
    assert result.returncode == 0, result.stderr
    with (tmp_path / "out" / "runs.csv").open() as file:
        (row,) = list(csv.DictReader(file))
    assert (row["seed"], row["reached"], row["episodes"]) == ("3", "True", "2")
    assert "seed 3 episode 2:" in result.stderr
    # A target no episode reaches: all of the recipe's 6 episodes, marked not reached.
    result = run_benchmark(
        "learning_speed",
        "--recipe",
        str(recipe),
        "--seeds",
        "3",
        "--window",
        "2",
        "--target",
        "100",
        "--label",
        "never",
        "--out",
        str(tmp_path / "out"),
    )
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| never |" in report and "6 (not reached)" in report


def test_a_shipped_training_log_gives_the_episode_where_its_mean_first_reached(
    tmp_path, run_benchmark
):
    log = ROOT / "models" / "learned" / "experts" / "default" / "training_log.csv"
    with log.open() as file:
        distances = [float(row["distance_m"]) for row in csv.DictReader(file)]
    first = next(i for i in range(10, len(distances) + 1) if sum(distances[i - 10 : i]) >= 30.0)
    result = run_benchmark("learning_speed", "--training-log", str(log), "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    with (tmp_path / "runs.csv").open() as file:
        (row,) = list(csv.DictReader(file))
    assert int(row["episodes"]) == first and row["reached"] == "True"


def test_a_missing_recipe_is_refused_by_name(tmp_path, run_benchmark):
    result = run_benchmark("learning_speed", "--recipe", str(tmp_path / "nope.yaml"))
    assert result.returncode == 2 and "no such file" in result.stderr
    assert "Traceback" not in result.stderr
