"""The cone benchmark: the summary of a table, the shared cone tables, the files written."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.bench.cones import DEFINITIONS, benchmark_cones, format_table, run_cone_bench
from lidarcam.datasets.cones import read_cone_table, read_cone_tables
from lidarcam.errors import DataError


def test_clean_table_summary(cones, tmp_path, rng):
    tables, records = cones.table(tmp_path, cones.clean_rows(rng))
    summary = benchmark_cones(records, tables=tables)
    assert summary["findings"] == []
    cam = summary["sensors"]["Cam"]
    assert cam["n"] == 8
    assert cam["slope_per_m"] == pytest.approx(0.05, abs=0.01)
    assert cam["without_flagged_rows"]["n"] == 8 and cam["without_flagged_rows"]["left_out"] == []
    (column,) = cam["table_error_column"]
    assert column["header"] == "Cam Error"
    assert column["convention"].startswith("absolute or signed")  # no negative errors
    assert summary["tables"][0]["layout"] == "wide" and summary["tables"][0]["measurements"] == 8
    assert set(DEFINITIONS) >= {"n", "mean_abs_error_m", "by_distance", "best_by_distance"}


def test_duplicate_rows_are_left_out_of_the_cleaned_statistics(cones, tmp_path, rng):
    lines = cones.clean_rows(rng)
    tables, records = cones.table(tmp_path, [*lines, lines[2].replace("C2", "C9", 1)])
    cam = benchmark_cones(records, tables=tables)["sensors"]["Cam"]
    assert cam["n"] == 9
    assert cam["without_flagged_rows"]["n"] == 8
    assert cam["without_flagged_rows"]["left_out"] == ["C9"]


def test_pairs_table_error_column_cannot_be_checked(tmp_path):
    path = tmp_path / "b.tsv"
    path.write_text("True Distance\tError (Calculated - True)\n2\t0.2\n3\t-0.1\n4\t0.4\n")
    tables, records = read_cone_tables([path])
    (column,) = benchmark_cones(records, tables=tables)["sensors"]["b"]["table_error_column"]
    assert column["convention"].startswith("signed, as its header says")
    assert column["matching"] is None and column["tolerance_m"] is None


def test_no_measurements_is_an_error(cones, tmp_path, rng):
    _, records = cones.table(tmp_path, cones.clean_rows(rng))
    with pytest.raises(DataError, match="no cone measurements to benchmark"):
        benchmark_cones(records.select(np.zeros(len(records), bool)))


def test_shared_cone_tables_numbers_and_findings():
    a = shared_path("data", "cones", "obr_cones_appendix_a.tsv")
    b = shared_path("data", "cones", "obr_zed_appendix_b.tsv")
    tables, records = read_cone_tables([a, b], pairs_sensor="ZED (appendix B)")
    summary = benchmark_cones(records, tables=tables)
    zed, lidar = summary["sensors"]["Zed"], summary["sensors"]["LiDAR"]
    assert zed["n"] == lidar["n"] == 19
    assert zed["mean_abs_error_m"] == pytest.approx(0.6374, abs=1e-4)  # text: 0.63
    assert lidar["mean_abs_error_m"] == pytest.approx(0.0995, abs=1e-4)  # text: 0.08
    assert zed["table_error_column"][0]["convention"] == "absolute"
    assert summary["sensors"]["ZED (appendix B)"]["n"] == 34
    found = {(f["kind"], f["sensor"]): f for f in summary["findings"]}
    assert found[("duplicate_rows", None)]["rows"] in (
        ["obr_cones_appendix_a/Yellow 1", "obr_cones_appendix_a/Blue 9"],
        ["obr_cones_appendix_a/Orange 1", "obr_cones_appendix_a/Orange 4"],
    )
    assert [r.split("/")[1] for r in found[("mirrored_axis", "LiDAR")]["rows"]] == [
        "Orange 1", "Yellow 6", "Blue 7", "Orange 4",
    ]  # fmt: skip
    assert found[("implausible_column", "Zed")]["detail"].startswith(
        "Zed y = 0.01 * Zed x on all 19 rows"
    )
    assert len(found[("flipped_error_sign", "ZED (appendix B)")]["rows"]) == 4
    assert ("error_column_mismatch", "Zed") not in found
    # the cleaned statistics leave out the two repeated rows of the wide table, and the
    # four wrong-sign rows of the pairs table but not its chance repeats
    assert lidar["without_flagged_rows"]["n"] == 17
    assert lidar["without_flagged_rows"]["mean_abs_error_m"] == pytest.approx(0.0912, abs=1e-4)
    assert summary["sensors"]["ZED (appendix B)"]["without_flagged_rows"]["n"] == 30
    first_bin = summary["best_by_distance"][0]
    assert [r["sensor"] for r in first_bin["ranking"]] == ["LiDAR", "Zed", "ZED (appendix B)"]


def test_run_writes_every_output(cones, tmp_path, rng):
    """Figures are checked by the command's test; here the rest, without them."""
    path = tmp_path / "t.csv"
    path.write_text("\n".join([cones.HEADER, *cones.clean_rows(rng)]) + "\n")
    out = tmp_path / "out"
    summary = run_cone_bench([path], out, ConeBenchSettings(bins_m=(0, 8), figures=False))
    assert summary["outputs"] == ["summary.json", "settings.json", "cones_long.csv"]
    assert {p.name for p in out.iterdir()} == set(summary["outputs"])
    written = json.loads((out / "summary.json").read_text())
    assert written["outputs"] == summary["outputs"]
    assert [b["min_m"] for b in written["sensors"]["Cam"]["by_distance"]] == [0, 8]
    assert json.loads((out / "settings.json").read_text())["bins_m"] == [0, 8]
    long = read_cone_table(out / "cones_long.csv")
    assert long.layout == "long" and len(long.records) == 8


def test_output_path_must_be_a_folder(cones, tmp_path, rng):
    path = tmp_path / "t.csv"
    path.write_text("\n".join([cones.HEADER, *cones.clean_rows(rng)]) + "\n")
    with pytest.raises(DataError, match="exists and is not a directory"):
        run_cone_bench([path], path)


def test_text_table_one_line_per_sensor_and_the_findings(cones, tmp_path, rng):
    lines = cones.clean_rows(rng)
    tables, records = cones.table(tmp_path, [*lines, lines[2].replace("C2", "C9", 1)])
    text = format_table(benchmark_cones(records, tables=tables)).splitlines()
    assert text[0].split() == [
        "sensor", "n", "mean|e|", "median", "rmse", "max", "bias", "slope/m", "pos", "mean",
    ]  # fmt: skip
    assert text[2].split()[:2] == ["Cam", "9"]
    assert "findings: 1" in text
    assert any(line.strip().startswith("duplicate_rows [Cam] C2, C9") for line in text)
