"""The one error summary: statistics of a set of errors, bin labels, grouping of rows."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.bench.summary import (
    DISTANCE_BINS_M,
    STATISTICS,
    bin_label,
    bins_from_edges,
    error_statistics,
    grouped_statistics,
    in_bin,
    range_error_summary,
    row_values,
)


def test_error_statistics_known_values():
    s = error_statistics(np.array([0.1, -0.3, 0.2, 0.4]))
    assert (s["n"], s["n_estimated"], s["share_without_estimate"]) == (4, 4, 0.0)
    assert s["mean_abs_error_m"] == pytest.approx(0.25)
    assert s["median_abs_error_m"] == pytest.approx(0.25)
    assert s["p90_abs_error_m"] == pytest.approx(0.37)  # linear interpolation 0.3 .. 0.4
    assert s["max_abs_error_m"] == pytest.approx(0.4)
    assert s["rmse_m"] == pytest.approx(np.sqrt((0.01 + 0.09 + 0.04 + 0.16) / 4))
    assert s["bias_m"] == pytest.approx(0.1)
    assert s["median_error_m"] == pytest.approx(0.15)
    assert list(s) == list(STATISTICS)


def test_error_statistics_nan_none_and_inf_are_without_estimate():
    s = error_statistics([0.5, None, np.nan, np.inf, -1.5])
    assert (s["n"], s["n_estimated"]) == (5, 2)
    assert s["share_without_estimate"] == pytest.approx(0.6)
    assert s["mean_abs_error_m"] == pytest.approx(1.0) and s["bias_m"] == pytest.approx(-0.5)


def test_error_statistics_of_empty_and_unestimated_sets():
    empty = error_statistics(np.array([]))
    assert empty["n"] == 0 and empty["share_without_estimate"] is None
    assert all(empty[k] is None for k in STATISTICS[3:])
    none = error_statistics([None, None])
    assert none["n"] == 2 and none["share_without_estimate"] == 1.0
    assert none["median_abs_error_m"] is None


def test_statistics_match_numpy_on_random_errors(rng):
    e = rng.normal(0.2, 1.0, 101)
    s = error_statistics(e)
    assert s["median_abs_error_m"] == float(np.median(np.abs(e)))
    assert s["p90_abs_error_m"] == float(np.percentile(np.abs(e), 90))
    assert s["rmse_m"] == float(np.sqrt(np.mean(e**2)))


def test_bins_and_labels():
    assert DISTANCE_BINS_M == ((0, 10), (10, 20), (20, 40), (40, np.inf))
    assert [bin_label(lo, hi) for lo, hi in DISTANCE_BINS_M] == ["0-10", "10-20", "20-40", "40+"]
    assert bin_label(2.5, 7.5) == "2.5-7.5"
    assert bins_from_edges((0, 5)) == ((0.0, 5.0), (5.0, np.inf))
    d = np.array([0.0, 9.99, 10.0, np.nan, 50.0])
    assert in_bin(d, 0, 10).tolist() == [True, True, False, False, False]
    assert in_bin(d, 40, np.inf).tolist() == [False, False, False, False, True]


def rows_for_grouping():
    return [
        {"class": "Car", "true_distance_m": 5.0, "distance_error_m": 0.1, "center_error_m": 0.3},
        {"class": "Car", "true_distance_m": 15.0, "distance_error_m": -0.3, "center_error_m": 0.5},
        {"class": "Van", "true_distance_m": 45.0, "distance_error_m": None, "center_error_m": None},
    ]


def test_row_values_and_range_error_summary():
    rows = rows_for_grouping()
    assert np.isnan(row_values(rows, "distance_error_m")[2])
    assert np.isnan(row_values(rows, "missing_key")).all()
    s = range_error_summary(rows)
    assert s == {
        "n": 3,
        "share_without_estimate": 0.3333,
        "median_abs_distance_error_m": pytest.approx(0.2),
        "p90_abs_distance_error_m": pytest.approx(0.28),
        "median_center_error_m": pytest.approx(0.4),
    }
    assert range_error_summary(rows, share_decimals=None)["share_without_estimate"] == 1 - 2 / 3
    camera = [{"camera_distance_error_m": 1.0, "camera_center_error_m": 2.0}]
    assert range_error_summary(camera, "camera_")["median_abs_distance_error_m"] == 1.0
    assert range_error_summary([])["share_without_estimate"] is None


def test_grouped_statistics_by_class_and_distance_bin():
    g = grouped_statistics(rows_for_grouping())
    assert g["all"]["n"] == 3
    assert list(g["by_class"]) == ["Car", "Van"]
    assert g["by_class"]["Van"]["share_without_estimate"] == 1.0
    assert list(g["by_distance"]) == ["0-10", "10-20", "20-40", "40+"]
    assert [g["by_distance"][k]["n"] for k in g["by_distance"]] == [1, 1, 0, 1]
    assert g["by_distance"]["20-40"]["median_abs_distance_error_m"] is None
    custom = grouped_statistics(rows_for_grouping(), len, bins_m=bins_from_edges((0, 10)))
    assert custom == {
        "all": 3,
        "by_class": {"Car": 2, "Van": 1},
        "by_distance": {"0-10": 1, "10+": 2},
    }
