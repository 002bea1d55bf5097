"""Cell statistics and the report tables' pieces."""

import warnings

import numpy as np
import pytest

from drake_metaloco.studies.stats import (
    cell_summary,
    grid_cell,
    group_rows,
    mean_of_present,
    mean_std,
    table_head,
    table_row,
    welch_p_value,
)


def test_welch_p_value_and_summary():
    rng = np.random.default_rng(0)
    same = welch_p_value(rng.normal(0, 1, 50), rng.normal(0, 1, 50))
    different = welch_p_value(rng.normal(0, 1, 50), rng.normal(2, 1, 50))
    assert same > 0.01 and different < 1e-6
    rows = [
        {"distance_m": d, "fell": f, "desired_joint_jerk_rms": 1.0}
        for d, f in [(3.0, False), (1.0, True), (2.0, False)]
    ]
    summary = cell_summary(rows)
    assert summary["success_rate"] == pytest.approx(2 / 3)
    assert summary["distance_mean_m"] == pytest.approx(2.0)
    assert summary["distance_std_m"] == pytest.approx(1.0)


def test_mean_std_skips_missing_values_and_a_single_value_has_no_spread():
    assert mean_std([2.0, None, 4.0]) == (3.0, pytest.approx(np.sqrt(2)))
    assert mean_std([5.0]) == (5.0, 0.0)
    assert all(np.isnan(mean_std([None])))
    assert np.isnan(welch_p_value([1.0], [2.0, 3.0]))


def test_a_grid_cell_is_summarised_where_it_has_episodes_and_a_dash_where_not():
    episodes = [
        {"row": "a", "column": "x", "distance_m": d, "fell": False, "desired_joint_jerk_rms": 1}
        for d in (1.0, 3.0)
    ]
    groups, summary = group_rows(episodes), {}
    assert grid_cell(groups, summary, "a", "x") == "100 %, 2.00 ± 1.41 m"
    assert grid_cell(groups, summary, "a", "y") == "–"
    assert list(summary) == ["a"] and list(summary["a"]) == ["x"]
    assert table_head("model", "p") == ["| model | p |", "|---|---|"]
    assert table_row("a", "1", "2") == "| a | 1 | 2 |"


def test_a_cell_of_one_episode_shows_no_spread():
    from drake_metaloco.studies.stats import cell_summary, format_cell

    one = [{"distance_m": 2.5, "fell": False, "desired_joint_jerk_rms": 1.0}]
    assert format_cell(cell_summary(one)) == "100 %, 2.50 m (one episode)"
    assert "±" in format_cell(cell_summary(one * 2))


def test_the_mean_of_present_values_is_nan_where_none_is_and_warns_nowhere():
    nan = np.nan
    stack = np.array([[1.0, nan, nan], [3.0, 4.0, nan]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # np.nanmean: "Mean of empty slice" at the last
        mean = mean_of_present(stack)
    np.testing.assert_array_equal(mean, [2.0, 4.0, nan])
