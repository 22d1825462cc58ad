"""Extrinsic solver (closed form, fixed-plane refinement, rejection, diversity check) on
synthetic board features built from known geometry."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_features import (
    BOARD,
    CAMERA,
    FIXED,
    T_TRUE,
    make_capture,
    make_captures,
)

from lidarcam.calibration.extrinsic import (
    diversity_warning,
    initial_estimate,
    refine_extrinsic,
    solve_extrinsic,
    solve_planes_reference,
)
from lidarcam.calibration.features import CaptureFeatures
from lidarcam.calibration.settings import SolverSettings
from lidarcam.errors import CalibrationError
from lidarcam.geometry import make_transform, rotation_from_rpy, transform_difference


def test_initial_estimate_exact_without_noise():
    caps = make_captures(5)
    dt, dr = transform_difference(initial_estimate(caps), T_TRUE)
    assert dt < 1e-9 and dr < 1e-6


def test_solver_recovers_truth_exactly_without_noise():
    caps = make_captures(6, seed=1)
    res = solve_extrinsic(caps, CAMERA, BOARD, FIXED)
    dt, dr = transform_difference(res.T_cam_lidar, T_TRUE)
    assert dt < 1e-6 and dr < 1e-5
    assert res.used == list(range(6)) and not res.rejected
    for e in res.errors.values():
        assert e.reprojection_error_px < 1e-3 and e.translation_error_m < 1e-6


def test_solver_with_noise_within_tolerance_and_covariance_honest():
    caps = make_captures(20, seed=2, noise_m=0.02)
    res = solve_extrinsic(caps, CAMERA, BOARD, FIXED)
    dt, dr = transform_difference(res.T_cam_lidar, T_TRUE)
    assert dt < 0.01 and dr < 0.2
    std = res.std_rad_m
    assert res.covariance.shape == (6, 6)
    assert np.all(std > 0) and std[3:].max() < 0.01
    # the error is within a few sigma of the stated uncertainty
    err_t = np.abs(res.T_cam_lidar[:3, 3] - T_TRUE[:3, 3])
    assert np.all(err_t < 5 * std[3:] + 1e-4)


def test_reference_planes_exact_without_noise():
    caps = make_captures(5, seed=3)
    T0 = T_TRUE @ make_transform(rotation_from_rpy(0.02, 0.01, -0.03), [0.05, 0.02, -0.03])
    T = solve_planes_reference(
        [c.lidar.points for c in caps], [c.image.T_cam_board for c in caps], T0
    )
    dt, dr = transform_difference(T, T_TRUE)
    assert dt < 1e-8 and dr < 1e-6


def test_outlier_capture_rejected_with_reason():
    caps = make_captures(12, seed=4, noise_m=0.01)
    bad = caps[5]
    rng = np.random.default_rng(0)
    shift = make_transform(rotation_from_rpy(0.0, 0.08, 0.0), [0.0, 0.0, 0.0])
    # the LiDAR saw a different board pose than the camera (e.g. the board moved)
    wrong = make_capture(rng, shift @ bad.image.T_cam_board, noise_m=0.01, cid=bad.id)
    caps[5] = CaptureFeatures(bad.id, bad.image, wrong.lidar)
    res = solve_extrinsic(caps, CAMERA, BOARD, FIXED)
    assert 5 in res.rejected and 5 not in res.used
    assert "inconsistent with the other captures" in res.rejected[5]
    assert len(res.rejected) == 1
    dt, dr = transform_difference(res.T_cam_lidar, T_TRUE)
    assert dt < 0.01 and dr < 0.3


def test_parallel_boards_warn_and_covariance_shows_it():
    caps = make_captures(6, seed=5, parallel=True)
    msg = diversity_warning(caps, SolverSettings().diversity_min)
    assert msg and "nearly parallel" in msg
    res = solve_extrinsic(
        make_captures(6, seed=5, parallel=True, noise_m=0.01),
        CAMERA,
        BOARD,
        SolverSettings(reject_outliers=False, joint=False),
    )
    assert any("nearly parallel" in w for w in res.warnings)
    good = solve_extrinsic(make_captures(6, seed=5, noise_m=0.01), CAMERA, BOARD, FIXED)
    assert not any("pose diversity" in w for w in good.warnings)
    # with planes only, parallel boards leave the in-plane translation free: huge/inf sigma
    planes = SolverSettings(reject_outliers=False, use_edges=False, use_corners=False, joint=False)
    bad = solve_extrinsic(
        make_captures(6, seed=5, parallel=True, noise_m=0.01), CAMERA, BOARD, planes
    )
    ok = solve_extrinsic(make_captures(6, seed=5, noise_m=0.01), CAMERA, BOARD, planes)
    assert np.isfinite(ok.std_rad_m).all() and ok.std_rad_m[3:].max() < 0.01
    assert not np.isfinite(bad.std_rad_m[3:]).all() or bad.std_rad_m[3:].max() > 1.0


def test_too_few_captures_raise():
    caps = make_captures(2)
    with pytest.raises(
        CalibrationError, match=r"needs >= 3 usable captures, got 2 \(pose1, pose2\)"
    ):
        solve_extrinsic(caps, CAMERA, BOARD)


def test_refine_extrinsic_from_a_perturbed_start_and_quick_mode():
    caps = make_captures(8, seed=9, noise_m=0.005)
    start = T_TRUE @ make_transform(rotation_from_rpy(0.01, -0.01, 0.02), [0.03, -0.02, 0.02])
    T, info = refine_extrinsic(caps, start, CAMERA, BOARD, FIXED)
    dt, dr = transform_difference(T, T_TRUE)
    assert dt < 0.005 and dr < 0.1
    assert set(info) == {"covariance", "sigmas", "reduced_chi2", "n_residuals"}
    assert info["sigmas"]["plane"] >= FIXED.sigma_floor_fraction * FIXED.point_sigma_m
    T_quick, quick = refine_extrinsic(caps, T, CAMERA, BOARD, FIXED, info["sigmas"], quick=True)
    assert transform_difference(T_quick, T)[0] < 1e-3 and quick == {"sigmas": info["sigmas"]}
