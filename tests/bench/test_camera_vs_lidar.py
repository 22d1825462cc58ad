"""Camera vs LiDAR: the camera-range summary, mono against the bundled labels, the stereo
references and dense check on synthetic inputs, and the stereo bench on ../shared."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import SAMPLES, shared_path

from lidarcam.bench.camera_vs_lidar import (
    camera_range_summary,
    dense_check,
    grouped_camera_summary,
    lidar_box_reference,
    mono_row,
    offset_box_row,
    run_mono_bench,
    run_stereo_bench,
    stereo_box_row,
    stereo_variants,
)
from lidarcam.datasets.kitti import parse_label_line
from lidarcam.fusion.camera_range import CameraRangeEstimate, MonoSettings, StereoSettings

LABEL = "Car 0.00 0 -1.33 333.28 177.65 489.60 277.55 1.50 1.78 3.69 -3.29 1.46 12.65 -1.57"


def row(cls, true_d, est_d, reliable=True, centre=0.5):
    return {
        "class": cls,
        "true_distance_m": true_d,
        "distance_m": est_d,
        "distance_error_m": None if est_d is None else est_d - true_d,
        "center_error_m": None if est_d is None else centre,
        "reliable": reliable,
    }


def test_camera_range_summary_adds_signed_relative_and_unreliable():
    rows = [row("Car", 10.0, 11.0), row("Car", 20.0, 18.0, reliable=False), row("Car", 30.0, None)]
    s = camera_range_summary(rows)
    assert s["n"] == 3 and s["share_without_estimate"] == pytest.approx(1 / 3, abs=1e-15)
    assert s["median_abs_distance_error_m"] == pytest.approx(1.5)
    assert s["median_distance_error_m"] == pytest.approx(-0.5)
    assert s["median_relative_abs_distance_error"] == pytest.approx(0.1)  # 0.1 and 0.1
    assert s["share_unreliable"] == 0.5
    empty = camera_range_summary([])
    assert empty["n"] == 0 and empty["share_unreliable"] is None


def test_grouped_camera_summary_has_the_shared_groups_and_reliable_only():
    rows = [row("Car", 5.0, 5.5), row("Pedestrian", 25.0, 24.0, reliable=False)]
    g = grouped_camera_summary(rows)
    assert list(g["by_distance"]) == ["0-10", "10-20", "20-40", "40+"]
    assert set(g["by_class"]) == {"Car", "Pedestrian"}
    assert g["reliable_only"]["n"] == 1
    assert g["reliable_only"]["median_abs_distance_error_m"] == pytest.approx(0.5)


def test_mono_row_errors_against_the_label():
    label = parse_label_line(LABEL)
    est = CameraRangeEstimate(12.0, label.center_m + [0.0, 0.0, 2.0], "auto", 0, True, 12.0)
    r = mono_row("000134", label, est)
    assert r["true_distance_m"] == label.nearest_surface_distance_m()
    assert r["distance_error_m"] == pytest.approx(12.0 - r["true_distance_m"])
    assert r["center_error_m"] == pytest.approx(2.0)
    none = mono_row("000134", label, CameraRangeEstimate(None, None, "ground", 0, False))
    assert none["distance_error_m"] is None and none["center_error_m"] is None


def test_mono_bench_on_the_bundled_frames(tmp_path):
    report = run_mono_bench(SAMPLES / "kitti", 1, MonoSettings(), tmp_path)
    assert set(report["methods"]) == {"ground", "height", "auto"}
    assert report["bins_m"] == ["0-10", "10-20", "20-40", "40+"]
    objects = report["objects"]["auto"]
    assert len(objects) == len(report["objects"]["ground"]) > 10
    assert {o["frame"] for o in objects} == {"000114", "000134"}
    assert all(o["occluded"] <= 1 for o in objects)
    auto = report["methods"]["auto"]["all"]
    assert auto["n"] == len(objects) and auto["median_abs_distance_error_m"] < 3.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mono_000114.png", "mono_000134.png"]


def projection(uv, points_cam):
    points_cam = np.asarray(points_cam, float)
    return SimpleNamespace(uv=np.asarray(uv, float), points_cam=points_cam, depth=points_cam[:, 2])


def test_lidar_box_reference_uses_the_box_core():
    # a wall of points at 10 m inside the box, one far point inside, one point outside
    uv = [[50, 50], [52, 50], [48, 52], [50, 48], [51, 51], [90, 90]]
    pts = [[0, 0, 10.0], [0.1, 0, 10.0], [0, 0.1, 10.1], [0, 0, 9.9], [0, 0, 40.0], [0, 0, 5.0]]
    settings = StereoSettings()
    ref = lidar_box_reference(
        projection(uv, pts), np.zeros(3), (30, 30, 70, 70), "Car", 700.0, settings
    )
    assert ref["n_points"] == 5
    assert ref["median_depth_m"] == pytest.approx(10.0)
    assert ref["cluster_points"] == 4 and ref["cluster_median_depth_m"] == pytest.approx(
        10.0, abs=0.06
    )
    empty = lidar_box_reference(
        projection(uv, pts), np.zeros(3), (0, 0, 5, 5), "Car", 700.0, settings
    )
    assert empty == {"n_points": 0}


def test_dense_check_by_lidar_depth_bin():
    f, baseline = 700.0, 0.5
    calib = SimpleNamespace(P={2: np.array([[f, 0, 0, 0.0]])}, stereo_baseline_m=baseline)
    disparity = np.full((20, 40), np.nan, np.float32)
    disparity[:, :20] = f * baseline / 5.0  # stereo depth 5 m on the left half
    disparity[:, 20:30] = f * baseline / 25.0  # 25 m in the middle
    uv = [[5, 5], [6, 5], [7, 5], [25, 5], [35, 5]]  # the last one: no stereo there
    z = [5.0, 5.5, 4.0, 24.0, 8.0]
    out = dense_check(disparity, calib, projection(uv, [[0, 0, d] for d in z]))
    near, far = out["0-10"], out["20-40"]
    assert (near["n_lidar_points"], far["n_lidar_points"], out["40+"]["n_lidar_points"]) == (
        4,
        1,
        0,
    )
    assert near["share_with_stereo"] == 0.75
    assert near["median_abs_diff_m"] == pytest.approx(0.5, abs=1e-5)
    assert near["median_diff_m"] == pytest.approx(0.0, abs=1e-5)
    assert far["median_diff_m"] == pytest.approx(1.0, abs=1e-4)
    assert far["median_abs_diff_rel"] == pytest.approx(1 / 24, abs=1e-5)
    assert far["median_disparity_diff_px"] == pytest.approx(
        f * baseline * (1 / 25 - 1 / 24), abs=1e-4
    )
    assert out["40+"]["median_abs_diff_m"] is None and out["40+"]["share_with_stereo"] == 0.0


def test_box_rows_and_variants():
    est = CameraRangeEstimate(10.5, np.array([0.0, 0.0, 12.0]), "stereo", 300, True, 10.2)
    ref = {
        "n_points": 40,
        "median_depth_m": 10.0,
        "cluster_median_depth_m": 10.1,
        "cluster_near_range_m": 10.3,
        "fusion": {"distance_m": 10.4, "center_m": [0.0, 0.0, 11.0]},
    }
    r = stereo_box_row("car", "Car", (0, 0, 10, 10), est, ref)
    assert r["depth_minus_lidar_median_m"] == pytest.approx(0.2)
    assert r["distance_minus_lidar_near_m"] == pytest.approx(0.2)
    assert r["distance_minus_fusion_m"] == pytest.approx(0.1)
    assert r["center_minus_fusion_m"] == pytest.approx(1.0)
    o = offset_box_row("car", est, {"n_points": 0})
    assert o["distance_minus_fusion_m"] is None and o["depth_minus_lidar_median_m"] is None
    variants = stereo_variants(StereoSettings())
    assert variants["default"] == StereoSettings() and variants["block7"].block_size == 7


def test_stereo_bench_on_the_shared_stereo_frame():
    root = shared_path("data", "kitti_stereo", "training")
    boxes = [("car_red", "Car", (687, 180, 770, 253))]
    wls = {"wls": StereoSettings(wls=True)}
    report = run_stereo_bench(root, "000000", boxes, StereoSettings(), 1, None, wls)
    assert list(report["variants"]) == ["default", "wls"]
    default = report["variants"]["default"]
    (box,) = default["boxes"]
    assert box["name"] == "car_red" and abs(box["distance_minus_fusion_m"]) < 1.0
    assert list(default["dense"]) == ["0-10", "10-20", "20-40", "40+"]
    assert default["dense"]["0-10"]["median_abs_diff_m"] < 0.5
    assert abs(report["fitted_offset"]["disparity_offset_px"]) < 2
    assert report["variants"]["wls"]["boxes"][0]["distance_m"] is not None
