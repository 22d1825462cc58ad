"""The residual kernel shared by the solvers: problem stacking, pose parameters, residuals,
whitening, robust losses, the numerical Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_features import BOARD, CAMERA, T_TRUE, make_captures

from lidarcam.calibration.residuals import (
    TERMS,
    build_problem,
    initial_sigmas,
    loss_rho,
    loss_weights,
    pose_from_params,
    raw_residuals,
    residual_captures,
    subsample,
    whiten,
    whitened_jacobian,
)
from lidarcam.calibration.settings import SolverSettings
from lidarcam.geometry import make_transform

S = SolverSettings(use_pixels=True)


def test_subsample_even_and_complete():
    assert subsample(5, 10).tolist() == [0, 1, 2, 3, 4]
    idx = subsample(1000, 7)
    assert idx.size == 7 and idx[0] == 0 and idx[-1] == 999 and np.all(np.diff(idx) > 0)


def test_pose_from_params_zero_is_the_reference_and_left_rotation():
    R, t = pose_from_params(np.zeros(6), T_TRUE)
    assert np.allclose(make_transform(R, t), T_TRUE)
    x = np.r_[0.0, 0.0, np.pi / 2, 0.1, 0.2, 0.3]
    R, t = pose_from_params(x, np.eye(4))
    assert np.allclose(R @ [1.0, 0, 0], [0, 1.0, 0]) and np.allclose(t, [0.1, 0.2, 0.3])


def test_problem_and_residuals_zero_at_truth():
    caps = make_captures(3, seed=1)
    prob = build_problem(caps, T_TRUE, BOARD, CAMERA, S)
    n_pts = sum(len(c.lidar.points) for c in caps)
    assert prob.pts.shape == (n_pts, 3) and prob.corners_l.shape == (12, 3)
    assert prob.corners_uv.shape == (12, 2)
    raw = raw_residuals(np.zeros(6), T_TRUE, prob, CAMERA, S)
    assert list(raw) == list(TERMS)
    for k, r in raw.items():
        assert np.abs(r).max() < 1e-6, k
    rows = residual_captures(prob, raw)
    assert rows.size == whiten(raw, initial_sigmas(S)).size
    assert np.bincount(rows).tolist() == [rows.size // 3] * 3


def test_points_are_subsampled_and_terms_dropped_by_the_settings():
    caps = make_captures(2, seed=1)
    s = SolverSettings(max_points_per_capture=50, use_edges=False)
    prob = build_problem(caps, T_TRUE, BOARD, CAMERA, s)
    assert prob.pts.shape == (100, 3) and prob.edge.shape == (0, 3)
    assert set(raw_residuals(np.zeros(6), T_TRUE, prob, CAMERA, s)) == {"plane", "corner"}


def test_whiten_divides_by_sigma_in_term_order():
    raw = {"corner": np.array([3.0]), "plane": np.array([1.0, 2.0])}
    assert whiten(raw, {"plane": 2.0, "corner": 3.0}).tolist() == [0.5, 1.0, 1.0]


@pytest.mark.parametrize("loss", ["linear", "huber", "soft_l1", "cauchy", "arctan"])
def test_loss_weights_are_the_derivative_of_rho(loss):
    z = np.linspace(0.01, 9.0, 50)
    h = 1e-6
    numeric = (loss_rho(z + h, loss) - loss_rho(z - h, loss)) / (2 * h)
    assert np.allclose(loss_weights(z, loss), numeric, rtol=1e-5)
    assert np.allclose(loss_rho(np.zeros(1), loss), 0.0)


def test_whitened_jacobian_matches_a_plane_shift():
    caps = make_captures(3, seed=4)
    s = SolverSettings(use_edges=False, use_corners=False)
    prob = build_problem(caps, T_TRUE, BOARD, CAMERA, s)
    raw, r0, J = whitened_jacobian(T_TRUE, prob, CAMERA, s, initial_sigmas(s))
    assert J.shape == (r0.size, 6) and set(raw) == {"plane"}
    # d(plane residual)/d t = the capture's camera-frame normal / sigma
    assert np.allclose(J[:, 3:], prob.pts_n / s.point_sigma_m, atol=1e-6)
