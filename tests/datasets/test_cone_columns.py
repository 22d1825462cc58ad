"""Cone-table text: separators, cells, trailing notes, header recognition, layouts."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from lidarcam.datasets.cone_columns import (
    TableCells,
    detect_layout,
    detect_separator,
    field_of,
    is_number,
    is_truth,
    pair_convention,
)
from lidarcam.errors import DataError

P = Path("t.tsv")


def test_separator_from_the_header():
    assert detect_separator(P, 1, "a\tb,c") == "\t"
    assert detect_separator(P, 1, "a;b,c") == ";"
    assert detect_separator(P, 1, "a,b") == ","
    with pytest.raises(DataError, match=r"t.tsv: line 3, column 1: unknown separator"):
        detect_separator(P, 3, "a b c")


def test_cells_header_rows_and_trailing_notes():
    text = "\nTrue  Distance\tZed Distance\n2\t2.1\n\t\n3\t3.2\nCode link:\nhttps://x.org\n"
    cells = TableCells(P, text)
    assert cells.separator == "\t" and cells.header_line == 2
    assert cells.header == ["True Distance", "Zed Distance"]  # inner spaces collapsed
    assert cells.rows == [(3, ["2", "2.1"]), (5, ["3", "3.2"])]  # the empty line is skipped
    assert cells.ignored_lines == (6, 7)


def test_cells_numbers_missing_values_and_decimal_commas():
    cells = TableCells(P, "a;b\n1,5;-\n")
    assert cells.number(2, 0, "1,5") == 1.5  # decimal comma with a semicolon separator
    assert math.isnan(cells.number(2, 1, "-")) and math.isnan(cells.number(2, 1, " NA "))
    with pytest.raises(DataError, match=r"line 2, column 2 \('b'\): 'abc' is not a number"):
        cells.number(2, 1, "abc")
    with pytest.raises(DataError, match="'inf' is not a number"):
        cells.number(2, 1, "inf")


def test_cell_widths():
    cells = TableCells(P, "a\tb\tc\n1\t2\t3\t\t\n")
    cells.check_widths()  # padding empty cells are dropped
    assert cells.rows[0][1] == ["1", "2", "3"]
    with pytest.raises(DataError, match=r"line 2: ragged row: 2 cells, the header has 3; column 3"):
        TableCells(P, "a\tb\tc\n1\t2\n").check_widths()
    with pytest.raises(DataError, match="column 3 has no header"):
        TableCells(P, "a\tb\n1\t2\t3\n").check_widths()
    pairs = TableCells(P, "a\tb\tc\td\n1\t2\n")
    pairs.check_widths(pairs=True)  # a whole trailing pair may be absent
    assert pairs.rows[0][1] == ["1", "2", "", ""]


def test_empty_tables():
    with pytest.raises(DataError, match="empty table \\(no header line\\)"):
        TableCells(P, "\n \n")
    with pytest.raises(DataError, match="a header on line 1 but no data rows"):
        TableCells(P, "a\tb\n")


def test_is_number():
    assert is_number(" 2.5 ") and is_number("2,5") and not is_number("Code link:")


@pytest.mark.parametrize(
    "header, parsed",
    [
        ("LiDAR Distance (m)", ("LiDAR", "distance")),
        ("True x", ("True", "x")),
        ("cam_err", ("cam", "error")),
        ("Radar range [m]", ("Radar", "distance")),
        ("Cones", None),
        ("Notes", None),
    ],
)
def test_field_of_wide_headers(header, parsed):
    assert field_of(header) == parsed


def test_truth_prefixes():
    assert is_truth("True") and is_truth("ground_truth") and is_truth("Tape")
    assert not is_truth("Zed")


def test_pair_error_sign_conventions():
    assert pair_convention(P, "Error (Calculated - True)", 2) == 1.0
    assert pair_convention(P, "Error (true - measured)", 2) == -1.0
    assert pair_convention(P, "Error", 2) == 1.0  # none given: measured - true
    assert pair_convention(P, "True Distance", 1) is None
    with pytest.raises(DataError, match=r"column 2 \('Error \(abs\)'\): absolute errors"):
        pair_convention(P, "Error (abs)", 2)
    with pytest.raises(DataError, match="cannot tell the sign convention"):
        pair_convention(P, "Error (a - b)", 2)


@pytest.mark.parametrize(
    "header, layout",
    [
        ("cone,sensor,true_distance,distance", "long"),
        ("True Distance,Error (Calculated - True),True Distance,Error", "pairs"),
        ("True Distance,Error (Calculated - True),Zed Distance,Error", "wide"),
        ("Cones,True Distance,Zed Distance", "wide"),
    ],
)
def test_layout_from_the_header(header, layout):
    assert detect_layout(TableCells(P, header + "\n" + ",".join("1" * 4) + "\n")) == layout
