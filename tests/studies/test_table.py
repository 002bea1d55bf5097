"""episodes.csv: appending, new columns, removing rows, reading outcomes back."""

import csv

from drake_metaloco.studies.table import EpisodeTable, episode_outcomes


def test_a_new_column_rewrites_the_table_without_changing_earlier_values(tmp_path):
    table = EpisodeTable(tmp_path / "episodes.csv")
    table.append({"key": "a", "evaluations": 10000, "distance_m": 3.25})
    table.append({"key": "b", "evaluations": 10000, "distance_m": 1.0, "rmse": 0.1})
    with (tmp_path / "episodes.csv").open() as file:
        written = {row["key"]: row for row in csv.DictReader(file)}
    assert written["a"] == {"key": "a", "evaluations": "10000", "distance_m": "3.25", "rmse": ""}
    assert written["b"]["evaluations"] == "10000"
    outcomes = episode_outcomes(tmp_path / "episodes.csv")
    assert outcomes["a"] == {"key": "a", "evaluations": 10000.0, "distance_m": 3.25, "rmse": None}
    again = EpisodeTable(tmp_path / "episodes.csv")
    assert again.done_keys == {"a", "b"} and again.rows[0]["distance_m"] == 3.25


def test_removed_rows_are_gone_from_the_file_and_timing_columns_from_the_outcomes(tmp_path):
    table = EpisodeTable(tmp_path / "episodes.csv")
    for key in "abc":
        table.append({"key": key, "seed": 7, "fell": False, "wall_time_s": 1.5})
    assert table.remove({"b", "z"}) == 1 and table.remove({"z"}) == 0
    assert EpisodeTable(tmp_path / "episodes.csv").done_keys == {"a", "c"}
    outcomes = episode_outcomes(tmp_path / "episodes.csv")
    assert outcomes["a"] == {"key": "a", "seed": 7, "fell": False}


def test_a_row_cut_short_by_a_kill_is_dropped_and_its_episode_runs_again(tmp_path):
    path = tmp_path / "episodes.csv"
    table = EpisodeTable(path)
    for seed in (1, 2):
        table.append(
            {"row": "r", "column": "c", "seed": seed, "distance_m": 1.5, "key": f"r|c|{seed}"}
        )
    whole = path.read_text()
    path.write_text(whole + "r,c,3,2.2")  # killed while writing the third row
    reread = EpisodeTable(path)
    assert reread.done_keys == {"r|c|1", "r|c|2"}
    assert path.read_text() == whole
