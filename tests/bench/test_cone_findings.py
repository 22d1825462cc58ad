"""Cone table findings: every finding kind on small hand-made tables, and their absence."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.bench.cone_findings import (
    FINDING_KINDS,
    error_column_conventions,
    find_problems,
    flagged_indices,
)
from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.datasets.cones import read_cone_tables


def kinds(findings):
    return sorted({f["kind"] for f in findings})


def test_clean_table_has_no_findings(cones, tmp_path, rng):
    _, records = cones.table(tmp_path, cones.clean_rows(rng))
    assert find_problems(records, ConeBenchSettings()) == []


def test_duplicate_rows_for_every_sensor_and_for_one(cones, tmp_path, rng):
    lines = cones.clean_rows(rng)
    again = lines[2].replace("C2", "C9", 1)
    _, records = cones.table(tmp_path, [*lines, again])
    (f,) = find_problems(records, ConeBenchSettings())
    assert f["kind"] == "duplicate_rows" and f["sensor"] == "Cam"
    assert f["rows"] == ["C2", "C9"]
    assert "line 10" in f["detail"] and "line 4" in f["detail"]
    # two sensors, only one of them repeats: the finding names that sensor
    header = cones.HEADER + ",Lidar Distance"
    rows = [f"{line},{float(line.split(',')[3]) + 0.01 * i:.2f}" for i, line in enumerate(lines)]
    rows.append(again + ",9.99")
    _, records = cones.table(tmp_path, rows, header)
    dups = [f for f in find_problems(records, ConeBenchSettings()) if f["kind"] == "duplicate_rows"]
    assert [(f["sensor"], f["rows"]) for f in dups] == [("Cam", ["C2", "C9"])]


def test_pairs_duplicates_warn_they_may_be_chance(tmp_path):
    path = tmp_path / "b.tsv"
    path.write_text("True Distance\tError (Calculated - True)\n2\t0.2\n2\t0.2\n3\t0.3\n4\t0.4\n")
    _, records = read_cone_tables([path])
    (f,) = [f for f in find_problems(records, ConeBenchSettings()) if f["kind"] == "duplicate_rows"]
    assert f["sensor"] == "b" and "by chance" in f["detail"]
    assert f["_drop"] == []  # a chance repeat is not left out of the cleaned statistics


def test_mirrored_axis(cones, tmp_path, rng):
    lines = cones.clean_rows(rng)
    cells = lines[3].split(",")
    cells[5] = f"{-float(cells[5]):.2f}"  # the sensor's y sign flipped on one cone
    lines[3] = ",".join(cells)
    _, records = cones.table(tmp_path, lines)
    findings = find_problems(records, ConeBenchSettings())
    assert kinds(findings) == ["mirrored_axis"]
    assert findings[0]["sensor"] == "Cam" and findings[0]["rows"] == ["C3"]
    assert "Cam y has the wrong sign" in findings[0]["detail"]
    flagged = flagged_indices(records, findings, ("mirrored_axis",))
    assert np.flatnonzero(flagged).tolist() == [3]
    assert not flagged_indices(records, findings, ("duplicate_rows",)).any()


def test_implausible_fraction_column(cones, tmp_path, rng):
    lines = []
    for line in cones.clean_rows(rng):
        c = line.split(",")
        c[5] = f"{0.01 * float(c[4]):.3f}"  # y = 1 % of x: a derived placeholder column
        c[6] = f"{np.hypot(float(c[4]), float(c[5])):.2f}"
        c[7] = f"{abs(float(c[6]) - float(c[3])):.2f}"
        lines.append(",".join(c))
    _, records = cones.table(tmp_path, lines)
    imp = [f for f in find_problems(records, ConeBenchSettings()) if f["kind"] != "mirrored_axis"]
    assert kinds(imp) == ["implausible_column"]
    assert imp[0]["sensor"] == "Cam" and len(imp[0]["rows"]) == 8
    assert imp[0]["detail"].startswith("Cam y = 0.01 * Cam x on all 8 rows")


def test_implausible_distance_disagreeing_with_its_coordinates(cones, tmp_path, rng):
    lines = cones.clean_rows(rng)
    c = lines[4].split(",")
    c[6] = f"{float(c[6]) + 0.5:.2f}"
    c[7] = f"{abs(float(c[6]) - float(c[3])):.2f}"
    lines[4] = ",".join(c)
    _, records = cones.table(tmp_path, lines)
    (f,) = find_problems(records, ConeBenchSettings())
    assert f["kind"] == "implausible_column" and f["rows"] == ["C4"]
    assert "Cam Distance disagrees with hypot(x, y)" in f["detail"]


@pytest.mark.parametrize("signed", [False, True])
def test_error_column_convention_and_mismatch(cones, tmp_path, rng, signed):
    lines = []
    for i, line in enumerate(cones.clean_rows(rng)):
        c = line.split(",")
        if i % 2:  # make half the camera readings short, so abs and signed differ
            c[4], c[5], c[6] = f"{float(c[4]) * 0.9:.2f}", f"{float(c[5]) * 0.9:.2f}", ""
            c[6] = f"{np.hypot(float(c[4]), float(c[5])):.2f}"
        e = float(c[6]) - float(c[3])
        c[7] = f"{(e if signed else abs(e)):.2f}"
        lines.append(",".join(c))
    c = lines[5].split(",")
    c[7] = f"{float(c[7]) + 0.3:.2f}"  # the table's own error is wrong on one row
    lines[5] = ",".join(c)
    _, records = cones.table(tmp_path, lines)
    (f,) = find_problems(records, ConeBenchSettings())
    assert f["kind"] == "error_column_mismatch" and f["rows"] == ["C5"]
    ((key, column),) = error_column_conventions(records, ConeBenchSettings()).items()
    assert key == ("Cam", str(tmp_path / "t.csv"))
    assert column["convention"] == ("signed (measured - true)" if signed else "absolute")
    assert (column["matching"], column["n"], column["mismatch"].tolist()) == (7, 8, [5])


def test_flipped_error_sign(tmp_path, rng):
    true = np.repeat(np.arange(2.0, 14.0, 2.0), 2)
    err = 0.5 * true + rng.normal(0, 0.1, true.size)
    err[7] = -err[7]  # entered with the wrong sign
    path = tmp_path / "zed.tsv"
    text = "True Distance\tError (Calculated - True)\n"
    text += "".join(f"{t:.0f}\t{e:.2f}\n" for t, e in zip(true, err))
    path.write_text(text)
    _, records = read_cone_tables([path], pairs_sensor="ZED")
    findings = find_problems(records, ConeBenchSettings())
    assert kinds(findings) == ["flipped_error_sign"]
    assert findings[0]["sensor"] == "ZED" and findings[0]["rows"] == ["line 9 pair 1"]
    assert findings[0]["_drop"] == [7]


def test_findings_are_sorted_by_kind(cones, tmp_path, rng):
    lines = cones.clean_rows(rng)
    cells = lines[3].split(",")
    cells[5] = f"{-float(cells[5]):.2f}"
    lines[3] = ",".join(cells)
    lines.append(lines[1].replace("C1", "C8", 1))
    _, records = cones.table(tmp_path, lines)
    found = [f["kind"] for f in find_problems(records, ConeBenchSettings())]
    assert found == sorted(found, key=FINDING_KINDS.index)
    assert set(found) == {"duplicate_rows", "mirrored_axis"}
