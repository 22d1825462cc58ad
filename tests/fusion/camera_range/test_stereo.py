"""Stereo range: SGBM disparity of a synthetic pair with known planes, depth, the per-box
rule (background rejected, nearest surface), the depth clustering, validation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.camera_range.stereo import (
    StereoSettings,
    foreground_cluster,
    stereo_depth_m,
    stereo_disparity,
    stereo_ranges,
)


def core(array, box, pad=5):
    x1, y1, x2, y2 = box
    return array[y1 + pad : y2 - pad, x1 + pad : x2 - pad]


def test_disparity_recovers_known_planes(stereo_scene):
    s = stereo_scene
    fg = core(s.disparity, s.box)
    bg = s.disparity[10:40, 80:130]
    assert np.isfinite(fg).mean() > 0.9 and np.isfinite(bg).mean() > 0.9
    assert abs(np.nanmedian(fg) - s.d_fg) < 0.25
    assert abs(np.nanmedian(bg) - s.d_bg) < 0.25
    # no match possible left of min_disparity + num_disparities
    assert np.isnan(s.disparity[:, : s.settings.num_disparities - 1]).mean() > 0.9
    assert s.disparity.dtype == np.float32 and s.disparity.shape == (s.height, s.width)


def test_grayscale_matching_finds_the_same_patch(stereo_scene):
    s = stereo_scene
    grey = stereo_disparity(s.left, s.right, replace(s.settings, grayscale=True))
    assert abs(np.nanmedian(core(grey, s.box)) - s.d_fg) < 0.3


def test_disparity_offset_shifts_every_valid_disparity(stereo_scene):
    s = stereo_scene
    shifted = stereo_disparity(s.left, s.right, replace(s.settings, disparity_offset_px=1.5))
    both = np.isfinite(shifted) & np.isfinite(s.disparity)
    np.testing.assert_allclose(shifted[both] - s.disparity[both], 1.5, atol=1e-5)


def test_stereo_depth_is_f_b_over_d(stereo_scene):
    s = stereo_scene
    depth = stereo_depth_m(s.disparity, s.calib)
    assert depth.dtype == np.float32
    assert np.nanmedian(core(depth, s.box)) == pytest.approx(8.0, rel=0.01)  # 400 * 0.5 / 25
    assert np.isnan(depth[np.isnan(s.disparity)]).all()
    with pytest.raises(DataError, match=r"shape \(H, W\)"):
        stereo_depth_m(s.disparity[None], s.calib)


def test_stereo_box_rejects_background_and_finds_near_surface(stereo_scene):
    s = stereo_scene
    # a box larger than the patch: its core holds background (20 m) around the object (8 m)
    box = np.array([[120, 35, 240, 135]], float)
    (est,) = stereo_ranges(s.disparity, s.calib, box, ["Car"], s.settings)
    assert est.method == "stereo" and est.reliable, est.note
    assert est.depth_m == pytest.approx(8.0, rel=0.02)
    # nearest point of the patch plane z = 8 m to the cam0_rect origin, in cam2 coordinates
    xn = (np.array([s.box[0], s.box[2]]) - s.width / 2) / s.f * 8.0
    yn = (np.array([s.box[1], s.box[3]]) - s.height / 2) / s.f * 8.0
    near = np.array([np.clip(0.06, *xn), np.clip(0.0, *yn), 8.0]) - [0.06, 0, 0]
    assert est.distance_m == pytest.approx(np.linalg.norm(near), abs=0.2)
    # centre: behind the surface by about half a car length (object straight ahead)
    assert 9.0 < est.center_m[2] < 10.5
    assert est.n_pixels > 0.5 * (0.6 * 80) * (0.6 * 70)


def test_unknown_class_gets_no_push_back(stereo_scene):
    s = stereo_scene
    box = [list(s.box)]
    (car,) = stereo_ranges(s.disparity, s.calib, box, ["Car"], s.settings)
    (thing,) = stereo_ranges(s.disparity, s.calib, box, ["Giraffe"], s.settings)
    assert thing.distance_m == pytest.approx(car.distance_m)
    assert thing.center_m[2] == pytest.approx(8.0, abs=0.2)  # the surface's median point
    assert car.center_m[2] > thing.center_m[2] + 1.0


def test_stereo_box_without_disparity_has_no_estimate(stereo_scene):
    s = stereo_scene
    (est,) = stereo_ranges(s.disparity, s.calib, [[0, 40, 30, 80]], ["Car"], s.settings)
    assert est.distance_m is None and est.center_m is None and not est.reliable
    assert "valid disparities" in est.note


def test_far_object_is_flagged_unreliable(stereo_scene):
    s = stereo_scene
    strict = replace(s.settings, min_reliable_disparity_px=30.0)
    (est,) = stereo_ranges(s.disparity, s.calib, [list(s.box)], ["Car"], strict)
    assert est.distance_m is not None and not est.reliable and "disparity" in est.note


def test_wls_fills_more_pixels(stereo_scene):
    s = stereo_scene
    filled = stereo_disparity(s.left, s.right, replace(s.settings, wls=True))
    assert np.isfinite(filled).mean() >= np.isfinite(s.disparity).mean()
    assert abs(np.nanmedian(core(filled, s.box)) - s.d_fg) < 0.3


def test_stereo_input_validation(stereo_scene):
    s = stereo_scene
    with pytest.raises(DataError, match="left image is"):
        stereo_disparity(s.left, s.right[:, :-1], s.settings)
    with pytest.raises(DataError, match="uint8"):
        stereo_disparity(s.left.astype(np.float32), s.right, s.settings)
    with pytest.raises(DataError, match=r"shape \(H, W\)"):
        stereo_ranges(s.disparity[None], s.calib, [s.box], ["Car"], s.settings)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"num_disparities": 50}, "multiple of 16"),
        ({"block_size": 4}, "odd"),
        ({"mode": "bm"}, "mode"),
        ({"cluster_rule": "median"}, "cluster_rule"),
        ({"core_fraction": (0.0, 0.5)}, "core_fraction"),
        ({"extent_prior": "box"}, "extent_prior"),
        ({"near_percentile": 120.0}, "near_percentile"),
    ],
)
def test_bad_stereo_settings(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        StereoSettings(**kwargs)


def test_foreground_cluster_prefers_near_cluster_with_share(rng):
    near = rng.normal(8.0, 0.1, 300)
    far = rng.normal(30.0, 0.5, 700)
    depth = np.concatenate([near, far])
    mask = foreground_cluster(depth, 0.04, 0.2)
    assert mask[:300].all() and not mask[300:].any()
    # a near cluster below the share is noise: the largest wins
    mask = foreground_cluster(np.concatenate([near[:50], far]), 0.04, 0.2)
    assert not mask[:50].any() and mask[50:].mean() > 0.95
    # the rules: largest, prior (closest to an expected depth), nearest
    both = np.concatenate([near, far])
    assert foreground_cluster(both, 0.04, 0.2, rule="largest")[300:].all()
    assert foreground_cluster(both, 0.04, 0.2, 27.0, rule="prior")[300:].all()
    assert foreground_cluster(both, 0.04, 0.2, 9.0, rule="prior")[:300].all()
    assert foreground_cluster(both, 0.04, 0.2, None, rule="prior")[:300].all()
    # two touching clusters split at the valley
    touching = np.concatenate([rng.normal(10.0, 0.3, 400), rng.normal(13.0, 0.3, 600)])
    mask = foreground_cluster(touching, 0.04, 0.2)
    assert mask[:400].mean() > 0.95 and mask[400:].mean() < 0.05
    assert foreground_cluster(np.zeros(0), 0.04, 0.2).shape == (0,)
