"""MATLAB-style per-capture errors and the cyclic corner matching."""

from __future__ import annotations

import numpy as np
from synthetic_features import CAMERA, T_TRUE, make_captures

from lidarcam.calibration.capture_errors import (
    capture_error,
    capture_errors,
    match_corners,
    mean_errors,
)
from lidarcam.geometry import make_transform, rotation_from_rpy


def test_match_corners_finds_cyclic_order():
    a = np.arange(12.0).reshape(4, 3) ** 1.5
    for order in ([1, 2, 3, 0], [3, 2, 1, 0], [2, 1, 0, 3]):
        assert np.allclose(match_corners(a[order], a), a)


def test_capture_error_zero_at_truth_and_grows_with_a_shift():
    cap = make_captures(1, seed=2)[0]
    e = capture_error(T_TRUE, cap.image, cap.lidar, CAMERA)
    assert e.translation_error_m < 1e-9 and e.rotation_error_deg < 1e-5
    assert e.reprojection_error_px < 1e-6 and e.plane_rms_m < 1e-9
    shifted = make_transform(np.eye(3), [0.05, 0.0, 0.0]) @ T_TRUE
    e = capture_error(shifted, cap.image, cap.lidar, CAMERA)
    assert abs(e.translation_error_m - 0.05) < 1e-9 and e.rotation_error_deg < 1e-5
    assert e.reprojection_error_px > 5
    tilted = make_transform(rotation_from_rpy(0.0, np.radians(2.0), 0.0), [0, 0, 0]) @ T_TRUE
    assert abs(capture_error(tilted, cap.image, cap.lidar, CAMERA).rotation_error_deg - 2) < 0.5


def test_behind_the_camera_is_nan_and_means_skip_it():
    caps = make_captures(3, seed=2)
    flipped = make_transform(np.diag([1.0, -1.0, -1.0]), [0, 0, 0]) @ T_TRUE  # boards behind
    errs = capture_errors(flipped, [c.image for c in caps], [c.lidar for c in caps], CAMERA)
    assert all(np.isnan(e.reprojection_error_px) for e in errs)
    good = capture_errors(T_TRUE, [c.image for c in caps], [c.lidar for c in caps], CAMERA)
    mean = mean_errors(errs[:1] + good)
    assert mean["reprojection_error_px"] < 1e-6 and mean["translation_error_m"] > 0.1 / 3
    assert mean_errors([]) == dict.fromkeys(
        ("translation_error_m", "rotation_error_deg", "reprojection_error_px")
    )
