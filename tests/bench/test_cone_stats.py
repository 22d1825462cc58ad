"""Cone statistics: range errors, bins, trends, position errors, the ranking per bin."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.bench.cone_stats import (
    best_by_distance,
    by_distance,
    linear_trend,
    position_statistics,
    range_error_statistics,
    sensor_summary,
    theil_sen,
)


def test_range_error_statistics_known_values():
    s = range_error_statistics(np.array([0.1, -0.3, 0.2, np.nan]))
    assert s["n"] == 3
    assert s["mean_abs_error_m"] == pytest.approx(0.2)
    assert s["median_abs_error_m"] == pytest.approx(0.2)
    assert s["rmse_m"] == pytest.approx(np.sqrt((0.01 + 0.09 + 0.04) / 3), abs=1e-6)
    assert s["max_abs_error_m"] == pytest.approx(0.3)
    assert s["bias_m"] == pytest.approx(0.0)
    assert range_error_statistics(np.array([]))["mean_abs_error_m"] is None
    # rounded to micrometres
    assert range_error_statistics(np.array([1 / 3]))["bias_m"] == 0.333333


def test_by_distance_bins():
    true = np.array([1.0, 4.9, 5.0, 9.0, 12.0, 30.0])
    bins = by_distance(true, 0.1 * true, (0.0, 5.0, 10.0))
    assert [b["n"] for b in bins] == [2, 2, 2]
    assert bins[0]["min_m"] == 0 and bins[2]["max_m"] is None
    assert bins[2]["bias_m"] == pytest.approx(2.1)
    # rows nearer than the first edge are in no bin; an empty bin has no statistics
    bins = by_distance(true, 0.1 * true, (2.0, 40.0))
    assert [b["n"] for b in bins] == [5, 0] and bins[1]["mean_abs_error_m"] is None


def test_linear_trend_and_its_degenerate_cases():
    t = np.array([2.0, 4.0, 6.0, np.nan])
    assert linear_trend(t, 0.1 * t + 0.5) == pytest.approx((0.1, 0.5))
    assert linear_trend(np.array([3.0, 3.0]), np.array([0.1, 0.2])) is None
    assert linear_trend(np.array([3.0]), np.array([0.1])) is None


def test_sensor_summary_slope_and_position(cones, tmp_path):
    # a sensor reading exactly 10 % long: slope 0.1 m/m, intercept 0
    lines = [f"C{i},{d},0,{d},{d * 1.1:.4f},0,{d * 1.1:.4f},{d * 0.1:.4f}" for i, d in
             enumerate([2.0, 4.0, 6.0, 8.0])]  # fmt: skip
    _, records = cones.table(tmp_path, lines)
    s = sensor_summary(records, ConeBenchSettings())
    assert s["n"] == 4
    assert s["slope_per_m"] == pytest.approx(0.1, abs=1e-6)
    assert s["intercept_m"] == pytest.approx(0.0, abs=1e-6)
    assert s["position_error_m"]["mean"] == pytest.approx(0.5)
    assert [b["n"] for b in s["by_distance"]] == [2, 2, 0]


def test_position_statistics_skip_missing():
    p = position_statistics(np.array([3.0, 4.0, np.nan]))
    assert p == {"n": 2, "mean": 3.5, "median": 3.5, "rmse": pytest.approx(3.535534), "max": 4.0}
    assert position_statistics(np.array([np.nan]))["mean"] is None


def test_best_by_distance_ranks_sensors_and_leaves_out_empty_ones():
    def sensor(*bins):
        return {"by_distance": [
            {"min_m": lo, "max_m": hi, "n": n, "mean_abs_error_m": m} for lo, hi, n, m in bins
        ]}  # fmt: skip

    sensors = {
        "A": sensor((0.0, 5.0, 3, 0.4), (5.0, None, 0, None)),
        "B": sensor((0.0, 5.0, 2, 0.1), (5.0, None, 4, 0.9)),
    }
    near, far = best_by_distance(sensors)
    assert [r["sensor"] for r in near["ranking"]] == ["B", "A"]
    assert [r["sensor"] for r in far["ranking"]] == ["B"] and far["max_m"] is None
    assert best_by_distance({}) == []


def test_theil_sen_ignores_a_wild_point(rng):
    x = np.linspace(1, 20, 3000)
    y = 0.3 * x - 1 + rng.normal(0, 0.05, x.size)
    y[::10] += 50  # 10 % wild points
    slope, intercept = theil_sen(x, y)
    assert slope == pytest.approx(0.3, abs=0.02)
    assert intercept == pytest.approx(-1, abs=0.3)
