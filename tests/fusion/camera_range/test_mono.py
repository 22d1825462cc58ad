"""Monocular range: cars and pedestrians on a known road (ground contact, class height,
their combination), the horizon from a pitched calibration, cut and unknown boxes,
validation."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.kitti import KittiLabel
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.camera_range.common import DEFAULT_CLASS_SIZES, class_size
from lidarcam.fusion.camera_range.mono import (
    MonoSettings,
    ground_up_cam0,
    horizon_row_px,
    mono_ranges,
)


@pytest.mark.parametrize("x, z", [(0.5, 12.0), (-4.0, 25.0), (3.0, 40.0)])
def test_ground_and_height_on_a_level_road(level_rig, project_label, car_on_ground, x, z):
    calib, size = level_rig.calib, (level_rig.width, level_rig.height)
    label = car_on_ground(x, z)
    box = project_label(calib, label)
    truth = label.nearest_surface_distance_m()
    for method, tol in (("ground", 0.03), ("height", 0.06), ("auto", 0.05)):
        (est,) = mono_ranges(calib, size, [box], ["Car"], MonoSettings(method=method))
        assert est.distance_m == pytest.approx(truth, rel=tol), method
        assert np.linalg.norm(est.center_m - label.center_m) < 0.05 * z + 0.3, method
        assert est.method == method and est.n_pixels == 0
        assert est.reliable and est.sd_m > 0
    # COCO name, same size table entry
    (coco,) = mono_ranges(calib, size, [box], ["car"], MonoSettings(method="ground"))
    assert coco.distance_m == pytest.approx(truth, rel=0.03)


def test_uniform_extent_prior_moves_only_the_centre(level_rig, project_label, car_on_ground):
    calib, size = level_rig.calib, (level_rig.width, level_rig.height)
    box = project_label(calib, car_on_ground(0.0, 20.0))
    road, uniform = (
        mono_ranges(calib, size, [box], ["Car"], MonoSettings(method="ground", extent_prior=p))[0]
        for p in ("road", "uniform")
    )
    car = class_size("Car", DEFAULT_CLASS_SIZES)
    assert uniform.distance_m == road.distance_m
    # straight ahead: road pushes by half the length, uniform by (l + w) / pi
    push = uniform.center_m[2] - road.center_m[2]
    assert push == pytest.approx((car.length_m + car.width_m) / np.pi - car.length_m / 2, abs=0.05)


def test_auto_is_between_and_tighter(level_rig, project_label):
    calib, size = level_rig.calib, (level_rig.width, level_rig.height)
    label = KittiLabel(
        "Pedestrian", 0, 0, 0, (0, 0, 0, 0), (1.9, 0.66, 0.84), (1.0, 1.65, 20.0), 0.0
    )  # taller than the class prior: height method reads too near
    box = project_label(calib, label)
    g, h, a = (
        mono_ranges(calib, size, [box], ["Pedestrian"], MonoSettings(method=m))[0]
        for m in ("ground", "height", "auto")
    )
    assert h.depth_m < g.depth_m
    assert h.depth_m < a.depth_m < g.depth_m
    assert a.sd_m < min(g.sd_m, h.sd_m)
    assert class_size("Pedestrian", DEFAULT_CLASS_SIZES).height_m < 1.9


def test_auto_flags_a_disagreement(level_rig, project_label):
    calib, size = level_rig.calib, (level_rig.width, level_rig.height)
    giant = KittiLabel("Car", 0, 0, 0, (0, 0, 0, 0), (4.0, 1.6, 3.9), (0.0, 1.65, 15.0), 0.0)
    (est,) = mono_ranges(calib, size, [project_label(calib, giant)], ["Car"])
    assert est.method == "auto" and not est.reliable and "disagree" in est.note


def test_ground_uses_the_calibrated_pitch(level_rig, make_calib):
    f, cx, cy, w, h = level_rig.f, level_rig.cx, level_rig.cy, level_rig.width, level_rig.height
    pitched = make_calib(f, cx, cy, pitch_deg=1.0)
    assert horizon_row_px(level_rig.calib, w, h) == pytest.approx(cy, abs=1e-6)
    # pitched down: the horizon moves up in the image by about f * tan(1 deg)
    assert horizon_row_px(pitched, w, h) == pytest.approx(cy - f * np.tan(np.radians(1)), abs=0.5)
    # a ground point seen through the pitched camera is recovered only with ground_up="velo"
    a = np.radians(1.0)
    R_pitch = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    p = R_pitch @ np.array([0.0, 1.65, 30.0])  # road point in the level frame
    u = cx + f * (p[0] + 0.06) / p[2]
    v = cy + f * p[1] / p[2]
    box = [[u - 20, v - 30, u + 20, v]]
    (velo,) = mono_ranges(pitched, (w, h), box, ["Car"], MonoSettings(method="ground"))
    (flat,) = mono_ranges(
        pitched, (w, h), box, ["Car"], MonoSettings(method="ground", ground_up="level")
    )
    assert velo.depth_m == pytest.approx(p[2], rel=0.01)
    assert abs(flat.depth_m - p[2]) > 3.0


def test_ground_up_from_the_lidar_or_level(level_rig, make_calib):
    np.testing.assert_allclose(ground_up_cam0(level_rig.calib), [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(ground_up_cam0(level_rig.calib, "level"), [0.0, -1.0, 0.0])
    pitched = make_calib(level_rig.f, level_rig.cx, level_rig.cy, pitch_deg=2.0)
    up = ground_up_cam0(pitched)
    assert np.linalg.norm(up) == pytest.approx(1.0)
    assert np.degrees(np.arctan2(up[2], -up[1])) == pytest.approx(-2.0, abs=1e-9)
    with pytest.raises(ConfigError, match="ground_up must be"):
        ground_up_cam0(level_rig.calib, "imu")
    with pytest.raises(DataError, match="not near -y"):
        ground_up_cam0(make_calib(level_rig.f, level_rig.cx, level_rig.cy, pitch_deg=60.0))


def test_truncated_and_unknown_boxes(level_rig):
    calib, w, h = level_rig.calib, level_rig.width, level_rig.height
    boxes = [[500, 200, 900, h - 1], [600, 150, 640, 200], [0, 0, 100, 120]]
    ground, unknown, top_cut = mono_ranges(
        calib, (w, h), boxes, ["Car", "Giraffe", "Pedestrian"], MonoSettings(method="auto")
    )
    assert not ground.reliable and "bottom" in ground.note
    assert unknown.distance_m is None and "Giraffe" in unknown.note
    # top cut: height is cut, the bottom edge is above the horizon (no ground hit): the cut
    # height estimate is still given, flagged
    assert top_cut.method == "auto:height" and not top_cut.reliable and "cut" in top_cut.note
    (none,) = mono_ranges(calib, (w, h), boxes[2:], ["Pedestrian"], MonoSettings(method="ground"))
    assert none.distance_m is None and "horizon" in none.note
    (g,) = mono_ranges(calib, (w, h), boxes[:1], ["Car"], MonoSettings(method="ground"))
    assert g.distance_m is not None and not g.reliable


@pytest.mark.parametrize(
    "boxes, labels, size, match",
    [
        ([[1, 2, 3]], ["Car"], None, r"shape \(N, 4\)"),
        ([[1, 2, 3, 4]], ["Car", "Van"], None, "labels"),
        ([[5, 2, 3, 4]], ["Car"], None, "empty"),
        ([[np.nan, 2, 3, 4]], ["Car"], None, "non-finite"),
        ([[1, 2, 3, 4]], ["Car"], (0, 375), "image_size must be positive"),
        ([[1, 2, 3, 4]], ["Car"], "wide", r"image_size must be \(width, height\)"),
    ],
)
def test_mono_input_validation(level_rig, boxes, labels, size, match):
    size = (level_rig.width, level_rig.height) if size is None else size
    with pytest.raises(DataError, match=match):
        mono_ranges(level_rig.calib, size, boxes, labels)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"method": "sonar"}, "method"),
        ({"ground_up": "imu"}, "ground_up"),
        ({"extent_prior": "box"}, "extent_prior"),
        ({"camera_height_m": 0.0}, "camera_height_m"),
    ],
)
def test_bad_mono_settings(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        MonoSettings(**kwargs)


def test_no_boxes_no_estimates(level_rig):
    size = (level_rig.width, level_rig.height)
    assert mono_ranges(level_rig.calib, size, np.zeros((0, 4)), []) == []
