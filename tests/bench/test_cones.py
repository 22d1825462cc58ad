"""Cone benchmark: statistics, every finding kind on small hand-made tables, seed tables, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.bench.cones import (
    ConeBenchSettings,
    benchmark_cones,
    by_distance,
    error_statistics,
    find_problems,
    run_cone_bench,
)
from lidarcam.cli import main
from lidarcam.datasets.cones import read_cone_table, read_cone_tables
from lidarcam.errors import ConfigError

HEADER = "Cones,True x,True y,True Distance,Cam x,Cam y,Cam Distance,Cam Error"


def clean_rows(rng, n=8, noise=0.03):
    """Cones at 2..16 m with a camera reading 5 % long plus noise: nothing wrong."""
    lines = []
    for i in range(n):
        tx, ty = 2.0 + 2.0 * i, rng.uniform(-2.5, 2.5)
        td = np.hypot(tx, ty)
        scale = 1.05 + rng.normal(0, noise / td)
        mx, my = tx * scale, ty * scale
        md = np.hypot(mx, my)
        lines.append(
            f"C{i},{tx:.2f},{ty:.2f},{td:.2f},{mx:.2f},{my:.2f},{md:.2f},{abs(md - td):.2f}"
        )
    return lines


def table(tmp_path, lines, header=HEADER, name="t.csv"):
    path = tmp_path / name
    path.write_text("\n".join([header, *lines]) + "\n")
    return read_cone_tables([path])


def kinds(findings):
    return sorted({f["kind"] for f in findings})


def test_error_statistics_known_values():
    s = error_statistics(np.array([0.1, -0.3, 0.2, np.nan]))
    assert s["n"] == 3
    assert s["mean_abs_error_m"] == pytest.approx(0.2)
    assert s["median_abs_error_m"] == pytest.approx(0.2)
    assert s["rmse_m"] == pytest.approx(np.sqrt((0.01 + 0.09 + 0.04) / 3), abs=1e-6)
    assert s["max_abs_error_m"] == pytest.approx(0.3)
    assert s["bias_m"] == pytest.approx(0.0)
    assert error_statistics(np.array([]))["mean_abs_error_m"] is None


def test_by_distance_bins_and_slope(tmp_path):
    true = np.array([1.0, 4.9, 5.0, 9.0, 12.0, 30.0])
    bins = by_distance(true, 0.1 * true, (0.0, 5.0, 10.0))
    assert [b["n"] for b in bins] == [2, 2, 2]
    assert bins[0]["min_m"] == 0 and bins[2]["max_m"] is None
    assert bins[2]["bias_m"] == pytest.approx(2.1)
    # a sensor reading exactly 10 % long: slope 0.1 m/m, intercept 0
    lines = [f"C{i},{d},0,{d},{d * 1.1:.4f},0,{d * 1.1:.4f},{d * 0.1:.4f}" for i, d in
             enumerate([2.0, 4.0, 6.0, 8.0])]  # fmt: skip
    tables, records = table(tmp_path, lines)
    s = benchmark_cones(records, tables=tables)["sensors"]["Cam"]
    assert s["slope_per_m"] == pytest.approx(0.1, abs=1e-6)
    assert s["intercept_m"] == pytest.approx(0.0, abs=1e-6)
    assert s["position_error_m"]["mean"] == pytest.approx(0.5)
    assert s["table_error_column"][0]["convention"].startswith("absolute or signed")


def test_clean_table_has_no_findings(tmp_path, rng):
    tables, records = table(tmp_path, clean_rows(rng))
    summary = benchmark_cones(records, tables=tables)
    assert summary["findings"] == []
    assert summary["sensors"]["Cam"]["n"] == 8
    assert summary["sensors"]["Cam"]["slope_per_m"] == pytest.approx(0.05, abs=0.01)


def test_duplicate_rows_for_every_sensor_and_for_one(tmp_path, rng):
    lines = clean_rows(rng)
    again = lines[2].replace("C2", "C9", 1)
    tables, records = table(tmp_path, [*lines, again])
    (f,) = find_problems(records, ConeBenchSettings())
    assert f["kind"] == "duplicate_rows" and f["sensor"] == "Cam"
    assert f["rows"] == ["C2", "C9"]
    assert "line 10" in f["detail"] and "line 4" in f["detail"]
    # two sensors, only one of them repeats: the finding names that sensor
    header = HEADER + ",Lidar Distance"
    rows = [f"{line},{float(line.split(',')[3]) + 0.01 * i:.2f}" for i, line in enumerate(lines)]
    rows.append(again + ",9.99")
    _, records = table(tmp_path, rows, header)
    dups = [f for f in find_problems(records, ConeBenchSettings()) if f["kind"] == "duplicate_rows"]
    assert [(f["sensor"], f["rows"]) for f in dups] == [("Cam", ["C2", "C9"])]


def test_pairs_duplicates_warn_they_may_be_chance(tmp_path):
    path = tmp_path / "b.tsv"
    path.write_text("True Distance\tError (Calculated - True)\n2\t0.2\n2\t0.2\n3\t0.3\n4\t0.4\n")
    _, records = read_cone_tables([path])
    (f,) = [f for f in find_problems(records, ConeBenchSettings()) if f["kind"] == "duplicate_rows"]
    assert f["sensor"] == "b" and "by chance" in f["detail"]


def test_mirrored_axis(tmp_path, rng):
    lines = clean_rows(rng)
    cells = lines[3].split(",")
    cells[5] = f"{-float(cells[5]):.2f}"  # the sensor's y sign flipped on one cone
    lines[3] = ",".join(cells)
    _, records = table(tmp_path, lines)
    findings = find_problems(records, ConeBenchSettings())
    assert kinds(findings) == ["mirrored_axis"]
    assert findings[0]["sensor"] == "Cam" and findings[0]["rows"] == ["C3"]
    assert "Cam y has the wrong sign" in findings[0]["detail"]


def test_implausible_fraction_column(tmp_path, rng):
    lines = []
    for line in clean_rows(rng):
        c = line.split(",")
        c[5] = f"{0.01 * float(c[4]):.3f}"  # y = 1 % of x, like appendix A's Zed y
        c[6] = f"{np.hypot(float(c[4]), float(c[5])):.2f}"
        c[7] = f"{abs(float(c[6]) - float(c[3])):.2f}"
        lines.append(",".join(c))
    _, records = table(tmp_path, lines)
    imp = [f for f in find_problems(records, ConeBenchSettings()) if f["kind"] != "mirrored_axis"]
    assert kinds(imp) == ["implausible_column"]
    assert imp[0]["sensor"] == "Cam" and len(imp[0]["rows"]) == 8
    assert imp[0]["detail"].startswith("Cam y = 0.01 * Cam x on all 8 rows")


def test_implausible_distance_disagreeing_with_its_coordinates(tmp_path, rng):
    lines = clean_rows(rng)
    c = lines[4].split(",")
    c[6] = f"{float(c[6]) + 0.5:.2f}"
    c[7] = f"{abs(float(c[6]) - float(c[3])):.2f}"
    lines[4] = ",".join(c)
    _, records = table(tmp_path, lines)
    (f,) = find_problems(records, ConeBenchSettings())
    assert f["kind"] == "implausible_column" and f["rows"] == ["C4"]
    assert "Cam Distance disagrees with hypot(x, y)" in f["detail"]


@pytest.mark.parametrize("signed", [False, True])
def test_error_column_convention_and_mismatch(tmp_path, rng, signed):
    lines = []
    for i, line in enumerate(clean_rows(rng)):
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
    tables, records = table(tmp_path, lines)
    summary = benchmark_cones(records, tables=tables)
    (f,) = summary["findings"]
    assert f["kind"] == "error_column_mismatch" and f["rows"] == ["C5"]
    column = summary["sensors"]["Cam"]["table_error_column"][0]
    assert column["convention"] == ("signed (measured - true)" if signed else "absolute")
    assert (column["matching"], column["n"], column["header"]) == (7, 8, "Cam Error")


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


def test_settings_validation():
    with pytest.raises(ConfigError, match="strictly increasing"):
        ConeBenchSettings(bins_m=(0, 10, 5))
    with pytest.raises(ConfigError, match="bins_m must be finite distances >= 0"):
        ConeBenchSettings(bins_m=(-1.0,))
    with pytest.raises(ConfigError, match="error_tolerance_m must be > 0"):
        ConeBenchSettings(error_tolerance_m=0)
    with pytest.raises(ConfigError, match="flip_min_share must be <= 1"):
        ConeBenchSettings(flip_min_share=1.5)
    with pytest.raises(ConfigError, match="min_rows must be >= 2"):
        ConeBenchSettings(min_rows=1)


def test_seed_tables_numbers_and_findings():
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
    # the cleaned statistics leave out the two repeated rows of appendix A, and the four
    # wrong-sign rows of appendix B but not its chance repeats
    assert lidar["without_flagged_rows"]["n"] == 17
    assert lidar["without_flagged_rows"]["mean_abs_error_m"] == pytest.approx(0.0912, abs=1e-4)
    assert summary["sensors"]["ZED (appendix B)"]["without_flagged_rows"]["n"] == 30
    first_bin = summary["best_by_distance"][0]
    assert [r["sensor"] for r in first_bin["ranking"]] == ["LiDAR", "Zed", "ZED (appendix B)"]


def test_cli_writes_outputs_and_prints_table(tmp_path, rng, capsys):
    path = tmp_path / "t.csv"
    path.write_text("\n".join([HEADER, *clean_rows(rng)]) + "\n")
    out = tmp_path / "out"
    assert main(["bench", "cones", str(path), "--out", str(out), "--bins", "0,8"]) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[0].split()[:3] == ["sensor", "n", "mean|e|"]
    assert "findings: 0" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert [b["min_m"] for b in summary["sensors"]["Cam"]["by_distance"]] == [0, 8]
    assert json.loads((out / "settings.json").read_text())["bins_m"] == [0, 8]
    assert {p.name for p in out.iterdir()} >= {
        "summary.json", "settings.json", "cones_long.csv", "errors_by_distance.png",
        "top_view.png",
    }  # fmt: skip
    long = read_cone_table(out / "cones_long.csv")
    assert long.layout == "long" and len(long.records) == 8


def test_cli_bad_table_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "bad.tsv"
    path.write_text("Cones\tTrue Distance\tZed Distance\nA\t2\tabc\n")
    assert main(["bench", "cones", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.tsv: line 2, column 3 ('Zed Distance'): 'abc' is not a number" in err
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_run_without_figures(tmp_path, rng):
    path = tmp_path / "t.csv"
    path.write_text("\n".join([HEADER, *clean_rows(rng)]) + "\n")
    summary = run_cone_bench([path], tmp_path / "o", ConeBenchSettings(figures=False))
    assert summary["outputs"] == ["summary.json", "settings.json", "cones_long.csv"]


def test_theil_sen_ignores_a_wild_point(rng):
    from lidarcam.bench.cones import theil_sen

    x = np.linspace(1, 20, 3000)
    y = 0.3 * x - 1 + rng.normal(0, 0.05, x.size)
    y[::10] += 50  # 10 % wild points
    slope, intercept = theil_sen(x, y)
    assert slope == pytest.approx(0.3, abs=0.02)
    assert intercept == pytest.approx(-1, abs=0.3)
