"""Cone-table readers: the three layouts, separators, the long-CSV round trip, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.datasets.cones import (
    long_csv_text,
    measured_distance_m,
    read_cone_table,
    read_cone_tables,
    true_distance_m,
    write_long_csv,
)
from lidarcam.errors import DataError

WIDE = """Cones\tTrue x\tTrue y\tTrue Distance\tCam x\tCam y\tCam Distance\tCam Error\tLidar x\tLidar y\tLidar Distance\tLidar Error
Blue 1\t3.0\t4.0\t5.00\t3.3\t4.4\t5.50\t0.50\t3.0\t4.1\t5.08\t0.08
Blue 2\t6.0\t8.0\t10.00\t6.6\t8.9\t11.08\t1.08\t6.0\t8.0\t10.00\t0.00
Yellow 1\t2.0\t0.0\t2.00\t1.9\t0.1\t1.90\t0.10\t\t\t\t
"""  # noqa: E501

PAIRS = """True Distance\tError (Calculated - True)\tTrue Distance\tError (Calculated - True)
2\t0.24\t6\t1.5
3\t0.3\t
Code link:
https://example.org/x
"""


def write(tmp_path, text, name="table.tsv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_wide_table_sensors_by_prefix_and_missing_cells(tmp_path):
    table = read_cone_table(write(tmp_path, WIDE))
    r = table.records
    assert table.layout == "wide" and table.separator == "tab"
    assert r.sensors == ["Cam", "Lidar"]
    assert table.error_columns == {"Cam": "Cam Error", "Lidar": "Lidar Error"}
    assert table.missing == {"Lidar": ["Yellow 1"]}  # empty cells: the LiDAR did not see it
    assert len(r) == 5 and r.cone.tolist() == ["Blue 1", "Blue 1", "Blue 2", "Blue 2", "Yellow 1"]
    assert r.line.tolist() == [2, 2, 3, 3, 4]
    assert r.row.tolist() == [0, 0, 1, 1, 2]
    np.testing.assert_allclose(r.distance_m, [5.5, 5.08, 11.08, 10.0, 1.9])
    np.testing.assert_allclose(r.table_error_m, [0.5, 0.08, 1.08, 0.0, 0.1])
    np.testing.assert_allclose(true_distance_m(r), [5, 5, 10, 10, 2])


@pytest.mark.parametrize("sep", [",", ";"])
def test_comma_and_semicolon_tables_read_the_same(tmp_path, sep):
    text = WIDE.replace("\t", sep)
    if sep == ";":  # European spreadsheets: decimal commas
        text = text.replace("5.50", "5,50").replace("3.3", "3,3")
    r = read_cone_table(write(tmp_path, text, "t.csv")).records
    ref = read_cone_table(write(tmp_path, WIDE)).records
    for name in ("x_m", "y_m", "distance_m", "true_distance_m", "table_error_m"):
        np.testing.assert_allclose(getattr(r, name), getattr(ref, name))


def test_units_in_headers_and_coordinates_only(tmp_path):
    text = "name,true x (m),true y (m),radar x [m],radar y [m]\nc1,3,4,3.3,4.4\nc2,1,0,1.1,0\n"
    r = read_cone_table(write(tmp_path, text, "t.csv")).records
    assert r.sensors == ["radar"]
    np.testing.assert_allclose(true_distance_m(r), [5.0, 1.0])
    np.testing.assert_allclose(measured_distance_m(r), [5.5, 1.1])


def test_pairs_table_signed_errors_and_trailing_notes(tmp_path):
    table = read_cone_table(write(tmp_path, PAIRS, "zed_b.tsv"))
    r = table.records
    assert table.layout == "pairs" and r.sensors == ["zed_b"]  # the file stem
    assert table.ignored_lines == (4, 5)
    assert r.cone.tolist() == ["line 2 pair 1", "line 2 pair 2", "line 3 pair 1"]
    np.testing.assert_allclose(r.distance_m, [2.24, 7.5, 3.3])
    named = read_cone_table(write(tmp_path, PAIRS, "zed_b.tsv"), pairs_sensor="ZED")
    assert named.records.sensors == ["ZED"]


def test_pairs_table_true_minus_calculated_is_negated(tmp_path):
    text = "True Distance,Error (True - Measured)\n4,0.5\n8,-1\n"
    r = read_cone_table(write(tmp_path, text, "t.csv")).records
    np.testing.assert_allclose(r.distance_m, [3.5, 9.0])


def test_long_csv_round_trip(tmp_path):
    tables, records = read_cone_tables([write(tmp_path, WIDE), write(tmp_path, PAIRS, "b.tsv")])
    out = write_long_csv(tmp_path / "long.csv", records)
    back = read_cone_table(out)
    assert back.layout == "long" and back.separator == "comma"
    r = back.records
    assert r.cone.tolist() == records.cone.tolist()
    assert r.sensor.tolist() == records.sensor.tolist()
    assert r.row.tolist() == records.row.tolist()
    for name in ("true_x_m", "true_y_m", "true_distance_m", "x_m", "y_m", "distance_m"):
        np.testing.assert_array_equal(getattr(r, name), getattr(records, name))
    assert long_csv_text(r) == long_csv_text(records)
    assert records.cone[0] == "table/Blue 1"  # qualified by file stem with several tables


def test_per_table_keeps_sensors_apart(tmp_path):
    a, b = write(tmp_path, WIDE, "a.tsv"), write(tmp_path, WIDE, "b.tsv")
    _, merged = read_cone_tables([a, b])
    _, apart = read_cone_tables([a, b], per_table=True)
    assert merged.sensors == ["Cam", "Lidar"]
    assert apart.sensors == ["Cam (a)", "Lidar (a)", "Cam (b)", "Lidar (b)"]
    assert len(set(merged.row.tolist())) == 6  # rows of different tables stay distinct


def test_shared_wide_and_pairs_tables_read():
    a = read_cone_table(shared_path("data", "cones", "obr_cones_appendix_a.tsv"))
    b = read_cone_table(shared_path("data", "cones", "obr_zed_appendix_b.tsv"))
    assert a.records.sensors == ["Zed", "LiDAR"] and len(a.records) == 38
    assert b.layout == "pairs" and len(b.records) == 34 and b.ignored_lines == (19, 20)


# ---------------------------------------------------------------------------- bad input

BAD = [
    (
        "ragged_short",
        "Cones\tTrue Distance\tZed Distance\nA\t2\t2.1\nB\t3\n",
        r"t\.tsv: line 3: ragged row: 2 cells, the header has 3; column 3 \('Zed Distance'\)",
    ),
    (
        "ragged_long",
        "Cones\tTrue Distance\tZed Distance\nA\t2\t2.1\t9\n",
        r"t\.tsv: line 2: ragged row: 4 cells, the header has 3; column 4 has no header",
    ),
    (
        "non_numeric",
        "Cones\tTrue Distance\tZed Distance\nA\t2\t2.1\nB\t3\tabc\n",
        r"t\.tsv: line 3, column 3 \('Zed Distance'\): 'abc' is not a number",
    ),
    (
        "infinite",
        "Cones\tTrue Distance\tZed Distance\nA\tinf\t2.1\n",
        r"t\.tsv: line 2, column 2 \('True Distance'\): 'inf' is not a number",
    ),
    (
        "missing_truth",
        "Cones\tTrue x\tZed x\tZed y\nA\t2\t2.1\t0.1\n",
        r"t\.tsv: line 1: missing truth column: expected 'True Distance' or both",
    ),
    (
        "no_truth_value",
        "Cones\tTrue Distance\tZed Distance\nA\t\t2.1\n",
        r"t\.tsv: line 2, column 2 \('True Distance'\): no truth value for cone 'A'",
    ),
    (
        "no_sensor",
        "Cones\tTrue Distance\tNotes\nA\t2\tok\n",
        r"t\.tsv: line 1: no sensor columns",
    ),
    ("empty_file", "\n\n", r"t\.tsv: empty table \(no header line\)"),
    (
        "header_only",
        "Cones\tTrue Distance\tZed Distance\n",
        r"t\.tsv: empty table: a header on line 1 but no data rows",
    ),
    (
        "unknown_separator",
        "Cones|True Distance|Zed Distance\nA|2|2.1\n",
        r"t\.tsv: line 1, column 1: unknown separator",
    ),
    (
        "repeated_column",
        "Cones\tTrue Distance\tZed Distance\tZed Distance\nA\t2\t2.1\t2.2\n",
        r"t\.tsv: line 1, column 4: 'Zed Distance' repeats column 3",
    ),
    (
        "negative_distance",
        "Cones\tTrue Distance\tZed Distance\nA\t2\t-2.1\n",
        r"t\.tsv: line 2: negative distance -2\.1 m for cone 'A' \(Zed\)",
    ),
    (
        "pair_half_empty",
        "True Distance\tError (Calculated - True)\n2\t\n",
        r"t\.tsv: line 2, column 2 \('Error \(Calculated - True\)'\): empty, but its pair",
    ),
    (
        "pair_absolute",
        "True Distance\tError (|Calculated - True|)\n2\t0.1\n",
        r"t\.tsv: column 2 .*absolute errors cannot give a measured distance",
    ),
    (
        "sensor_without_distance",
        "Cones\tTrue Distance\tZed x\tZed Error\nA\t2\t2.1\t0.1\n",
        r"t\.tsv: line 1: sensor 'Zed' has no 'Zed Distance' and not both",
    ),
    (
        "long_missing_truth",
        "cone\tsensor\tdistance\nA\tzed\t2\n",
        r"t\.tsv: line 1: missing truth column: expected 'true_distance'",
    ),
    (
        "long_empty_sensor",
        "cone\tsensor\ttrue_distance\tdistance\nA\t\t2\t2.1\n",
        r"t\.tsv: line 2, column 2 \('sensor'\): empty",
    ),
    (
        "pairs_half_pair",
        "True Distance\tError (Calculated - True)\tTrue Distance\tError (Calculated - True)\n"
        "2\t0.1\t6\n",
        r"t\.tsv: line 2: ragged row: 3 cells, the header has 4; column 4",
    ),
    (
        "ragged_before_notes",
        "True Distance\tError (Calculated - True)\n2\t0.1\n3\nnote\n",
        r"t\.tsv: line 3: ragged row: 1 cells",
    ),
]


@pytest.mark.parametrize("text,match", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_tables_name_file_line_and_column(tmp_path, text, match):
    with pytest.raises(DataError, match=match):
        read_cone_table(write(tmp_path, text, "t.tsv"))


def test_unreadable_files(tmp_path):
    with pytest.raises(DataError, match=r"missing\.tsv: table file not found"):
        read_cone_table(tmp_path / "missing.tsv")
    bad = tmp_path / "latin1.tsv"
    bad.write_bytes("Cônes\tTrue Distance\n".encode("latin-1"))
    with pytest.raises(DataError, match=r"latin1\.tsv: not UTF-8 text"):
        read_cone_table(bad)
    with pytest.raises(DataError, match="no cone table given"):
        read_cone_tables([])


def test_name_column_anywhere_and_generated_names(tmp_path):
    r = read_cone_table(write(tmp_path, "True Distance,Cone,Cam Distance\n2,a,2.1\n", "t.csv"))
    assert r.records.cone.tolist() == ["a"]
    r = read_cone_table(write(tmp_path, "True Distance,Cam Distance\n2,2.1\n3,3.2\n", "t.csv"))
    assert r.records.cone.tolist() == ["line 2", "line 3"]


# ------------------------------------------------------------- issue 14: hostile tables


def test_nul_and_invisible_characters_in_a_header_are_refused(tmp_path):
    path = tmp_path / "nul.tsv"
    path.write_bytes(b"Cone\tTrue Distance\tLi\x00DAR Distance\nc1\t5\t5.1\n")
    with pytest.raises(DataError, match=r"nul\.tsv: NUL byte at offset 21 \(line 1, column 22\)"):
        read_cone_table(path)
    path.write_text("Cone\tTrue Distance\tLi\u200bDAR Distance\nc1\t5\t5.1\n", encoding="utf-8")
    with pytest.raises(
        DataError, match=r"nul\.tsv: line 1, character 22: control or invisible .*U\+200B"
    ):
        read_cone_table(path)
    path.write_text("Cone\tTrue Distance\tLiDAR Distance\nc\x1b[31m\t5\t5.1\n", encoding="utf-8")
    with pytest.raises(
        DataError, match=r"nul\.tsv: line 2, character 2: control or invisible .*U\+001B"
    ):
        read_cone_table(path)


def test_many_columns_bounded_and_linear(tmp_path, monkeypatch):
    import time

    from lidarcam import limits as lim

    monkeypatch.setattr(lim, "_CURRENT", None)
    n = 20_000
    header = "\t".join(["cone", "True Distance"] + [f"S{i} Distance" for i in range(n)])
    path = write(tmp_path, header + "\n" + "\t".join(["c1", "5"] + ["5.1"] * n) + "\n")
    with pytest.raises(DataError, match=r"table\.tsv: line 1: 20002 columns, more than the limit"):
        read_cone_table(path)
    lim.set_limits(max_columns=50_000)
    t0 = time.perf_counter()
    assert len(read_cone_table(path).records) == n
    long_header = write(
        tmp_path, "True" + "_" * 20_000 + "Distance\tLiDAR Distance\n5\t5.1\n", "u.tsv"
    )
    assert len(read_cone_table(long_header).records) == 1  # no backtracking on the header
    assert time.perf_counter() - t0 < 10  # ~0.5 s; quadratic was minutes
    monkeypatch.setattr(lim, "_CURRENT", None)
