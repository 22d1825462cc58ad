"""Reliability and sigma-calibration numbers of bench kitti, on hand-made rows."""

from __future__ import annotations

import pytest

from lidarcam.bench.kitti_sigma import (
    format_calibration,
    reliability_summary,
    sigma_calibration,
    sigma_figure,
)


def _row(cls, error, sigma, reliable, center_error=0.1, center_sigma=0.2):
    return {
        "class": cls,
        "distance_error_m": error,
        "distance_sigma_m": sigma,
        "reliable": reliable,
        "center_error_m": center_error,
        "center_sigma_m": center_sigma,
    }


ROWS = [
    _row("Car", 0.05, 0.1, True),
    _row("Car", -0.15, 0.1, True),  # within 2 sigma
    _row("Car", 3.0, 0.5, True),  # gross and reliable: counted
    _row("Pedestrian", 0.6, 1.0, False),
    _row("Pedestrian", None, None, False),  # no estimate: not counted
]


def test_reliability_summary_counts_what_it_says():
    s = reliability_summary(ROWS)
    assert s["n_estimated"] == 4 and s["n_reliable"] == 3
    assert s["reliable"] == pytest.approx(0.75)
    assert s["gross_reliable"] == 1
    assert s["reliable_within_0_5m"] == pytest.approx(2 / 3)
    assert s["sigma_coverage_1"] == pytest.approx(0.5)  # 0.05 <= 0.1, 0.6 <= 1.0
    assert s["sigma_coverage_2"] == pytest.approx(0.75)
    empty = reliability_summary([])
    assert empty["reliable"] is None and empty["sigma_coverage_1"] is None
    assert empty["gross_reliable"] == 0


def test_calibration_table_per_class_and_text(tmp_path):
    table = sigma_calibration(ROWS)
    assert list(table) == ["all", "Car", "Pedestrian"]
    assert table["Car"]["n"] == 3
    assert table["Car"]["distance_within_2_sigma"] == pytest.approx(2 / 3)
    assert table["Pedestrian"]["center_within_1_sigma"] == 1.0
    text = format_calibration(table)
    assert text.splitlines()[2].split()[:2] == ["Car", "3"]
    assert sigma_figure(ROWS, tmp_path / "s.png").stat().st_size > 1000
