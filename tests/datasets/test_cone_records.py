"""Cone records: selection, distances with their hypot fallback, the long-CSV text."""

from __future__ import annotations

import numpy as np

from lidarcam.datasets.cone_records import (
    LONG_COLUMNS,
    LONG_OPTIONAL,
    RecordBuilder,
    long_csv_text,
    measured_distance_m,
    true_distance_m,
    write_long_csv,
)


def two_records():
    builder = RecordBuilder()
    builder.add(
        cone="b1", sensor="Zed", row=0, source="t.tsv", line=2,
        true_distance_m=5.0, x_m=3.3, y_m=4.4, table_error_m=0.5,
    )  # fmt: skip
    builder.add(
        cone="y1", sensor="LiDAR", row=1, source="t.tsv", line=3,
        true_x_m=6.0, true_y_m=8.0, distance_m=10.25,
    )  # fmt: skip
    return builder.build()


def test_builder_types_and_missing_fields():
    r = two_records()
    assert len(r) == 2 and r.sensors == ["Zed", "LiDAR"]
    assert r.cone.dtype == object and r.row.dtype == np.int64 and r.x_m.dtype == np.float64
    assert np.isnan(r.distance_m[0]) and np.isnan(r.true_x_m[0]) and np.isnan(r.x_m[1])


def test_distances_fall_back_to_hypot():
    r = two_records()
    np.testing.assert_allclose(true_distance_m(r), [5.0, 10.0])
    np.testing.assert_allclose(measured_distance_m(r), [5.5, 10.25])


def test_select_keeps_every_field():
    r = two_records().select(np.array([False, True]))
    assert len(r) == 1 and r.cone.tolist() == ["y1"] and r.line.tolist() == [3]
    assert r.distance_m.tolist() == [10.25]


def test_long_csv_text_and_file(tmp_path):
    r = two_records()
    text = long_csv_text(r)
    lines = text.splitlines()
    assert lines[0] == ",".join(LONG_COLUMNS + LONG_OPTIONAL)
    assert lines[1] == "b1,Zed,,,5,3.3,4.4,,0.5"
    assert lines[2] == "y1,LiDAR,6,8,,,,10.25,"
    path = write_long_csv(tmp_path / "out" / "long.csv", r)
    assert path.read_text() == text
