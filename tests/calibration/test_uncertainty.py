"""Leave-one-out refits and errors, the jackknife covariance and the covariance a run
reports, on synthetic board features of known geometry."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_features import BOARD, CAMERA, FIXED, T_TRUE, make_captures

from lidarcam.calibration.capture_errors import capture_error
from lidarcam.calibration.extrinsic import solve_extrinsic
from lidarcam.calibration.uncertainty import (
    STATISTICAL,
    extrinsic_uncertainty,
    jackknife_covariance,
    leave_one_out,
    leave_one_out_fits,
    leave_one_out_transforms,
    marginal_leave_one_out_transforms,
)
from lidarcam.errors import ConfigError
from lidarcam.geometry import make_transform, transform_difference


def test_leave_one_out_close_to_full_fit():
    caps = make_captures(8, seed=6, noise_m=0.01)
    res = solve_extrinsic(caps, CAMERA, BOARD, FIXED)
    loo = leave_one_out(caps, res.used, res.T_cam_lidar, CAMERA, BOARD)
    assert set(loo) == set(res.used)
    for i, e in loo.items():
        full = capture_error(res.T_cam_lidar, caps[i].image, caps[i].lidar, CAMERA)
        # left out, a capture fits no better than when it was in the fit
        assert e.reprojection_error_px >= full.reprojection_error_px - 0.5
        assert e.reprojection_error_px < 20


def test_leave_one_out_needs_four_used_captures_and_follows_refits():
    caps = make_captures(6, seed=6, noise_m=0.01)
    res = solve_extrinsic(caps, CAMERA, BOARD, FIXED)
    assert leave_one_out(caps, [0, 1, 2], res.T_cam_lidar, CAMERA, BOARD) == {}
    fits = leave_one_out_fits(caps, [0, 2, 3, 5], res.T_cam_lidar, CAMERA, BOARD, FIXED)
    assert sorted(fits) == [0, 2, 3, 5]
    direct = leave_one_out_transforms(
        [caps[j] for j in (0, 2, 3, 5)], res.T_cam_lidar, CAMERA, BOARD, FIXED
    )
    assert all(np.array_equal(fits[i], T) for i, T in zip((0, 2, 3, 5), direct))
    given = [T_TRUE] * 4  # the fit's own refits are used as given
    errors = leave_one_out(caps, [0, 2, 3, 5], res.T_cam_lidar, CAMERA, BOARD, refits=lambda: given)
    assert errors[3] == capture_error(T_TRUE, caps[3].image, caps[3].lidar, CAMERA)


def test_leave_one_out_transforms_exact_without_noise():
    caps = make_captures(6, seed=1)
    for T in leave_one_out_transforms(caps, T_TRUE, CAMERA, BOARD, FIXED):
        dt, dr = transform_difference(T, T_TRUE)
        assert dt < 1e-9 and dr < 1e-7


def test_marginal_leave_one_out_of_a_linear_problem_is_exact():
    """Rows y = A x + noise with x = (6 shared, 6 per capture): removing a capture's rows
    and parameters, one Gauss-Newton step is the exact least-squares refit."""
    rng = np.random.default_rng(2)
    n, rows_per = 5, 20
    p = 6 + 6 * n
    A = np.zeros((n * rows_per, p))
    caps = np.repeat(np.arange(n), rows_per)
    for k in range(n):
        r = slice(k * rows_per, (k + 1) * rows_per)
        A[r, :6] = rng.normal(size=(rows_per, 6))
        A[r, 6 + 6 * k : 12 + 6 * k] = rng.normal(size=(rows_per, 6))
    y = rng.normal(size=n * rows_per)
    x_full = np.linalg.lstsq(A, y, rcond=None)[0]
    r = A @ x_full - y  # residuals at the solution; the "fit" sits at T = I
    out = marginal_leave_one_out_transforms(np.eye(4), A, r, A.T @ A, caps, n)
    for k, T in enumerate(out):
        keep_rows = caps != k
        keep = np.ones(p, bool)
        keep[6 + 6 * k : 12 + 6 * k] = False
        x_k = np.linalg.lstsq(A[keep_rows][:, keep], y[keep_rows], rcond=None)[0]
        dx = x_k[:6] - x_full[:6]
        assert np.allclose(T[:3, 3], dx[3:], atol=1e-9)


def test_jackknife_covariance_of_known_spread():
    rng = np.random.default_rng(4)
    shifts = rng.normal(0, 0.01, (40, 3))
    fits = [make_transform(T_TRUE[:3, :3], T_TRUE[:3, 3] + d) for d in shifts]
    C = jackknife_covariance(T_TRUE, fits)
    d = shifts - shifts.mean(0)
    assert np.allclose(C[3:, 3:], 39 / 40 * d.T @ d) and np.allclose(C[:3, :3], 0, atol=1e-20)
    with pytest.raises(ConfigError, match="needs >= 2"):
        jackknife_covariance(T_TRUE, fits[:1])


def test_extrinsic_uncertainty_jackknife_or_statistical():
    caps = make_captures(8, seed=6, noise_m=0.01)
    res = solve_extrinsic(caps, CAMERA, BOARD, FIXED)
    args = (caps, res.used, res.T_cam_lidar, res.covariance, CAMERA, BOARD, FIXED, res.sigmas)
    unc = extrinsic_uncertainty(*args)
    assert unc.method == "jackknife over the 8 leave-one-out fits"
    assert np.allclose(
        unc.covariance, jackknife_covariance(res.T_cam_lidar, list(unc.loo_transforms.values()))
    )
    assert unc.statistical is res.covariance and sorted(unc.loo_errors) == res.used
    off = extrinsic_uncertainty(*args, leave_one_out=False)
    assert off.method == STATISTICAL and off.covariance is res.covariance and not off.loo_errors
