"""Joint refinement of the extrinsic with every board pose (and per-ring range
corrections), on synthetic board features of known geometry."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_features import (
    BOARD,
    CAMERA,
    FIXED,
    T_TRUE,
    biased,
    make_captures,
    ring_ids,
)

from lidarcam.calibration import joint
from lidarcam.calibration.extrinsic import solve_extrinsic
from lidarcam.calibration.features import CaptureFeatures
from lidarcam.calibration.joint import refine_joint
from lidarcam.calibration.settings import SolverSettings
from lidarcam.errors import ConfigError
from lidarcam.geometry import (
    make_transform,
    rotation_from_rpy,
    transform_difference,
    transform_points,
)


def test_joint_refinement_exact_and_corrects_biased_pnp():
    rng = np.random.default_rng(7)
    caps = make_captures(8, seed=7)
    res = solve_extrinsic(caps, CAMERA, BOARD)  # joint is the default
    dt, dr = transform_difference(res.T_cam_lidar, T_TRUE)
    assert dt < 1e-5 and dr < 1e-4
    loo = res.loo_transforms()
    assert len(loo) == 8 and max(transform_difference(T, T_TRUE)[0] for T in loo) < 1e-4
    # PnP planes off by 1-2 cm in depth (as far boards give), corners exact: the joint fit
    # moves the boards onto the LiDAR planes, the fixed-plane fit inherits the depth error
    biased = []
    for c in make_captures(12, seed=8, noise_m=0.005):
        T = c.image.T_cam_board.copy()
        T[:3, 3] *= 1 + rng.uniform(0.004, 0.008)  # too far, like a slightly small board
        im = c.image
        biased.append(
            CaptureFeatures(
                c.id,
                type(im)(
                    im.corners_px,
                    T,
                    im.normal_cam,
                    transform_points(T, BOARD.board_center[None])[0],
                    transform_points(T, BOARD.outer_corner_points()),
                    im.reprojection_rms_px,
                ),
                c.lidar,
            )
        )
    fixed = solve_extrinsic(biased, CAMERA, BOARD, FIXED)
    joint = solve_extrinsic(biased, CAMERA, BOARD)
    assert (
        transform_difference(joint.T_cam_lidar, T_TRUE)[0]
        < 0.5 * transform_difference(fixed.T_cam_lidar, T_TRUE)[0]
    )
    assert res.covariance.shape == (6, 6) and np.isfinite(joint.covariance).all()


def test_joint_jacobian_matches_finite_differences():
    caps = make_captures(4, seed=3, noise_m=0.003)
    s = SolverSettings()
    J = joint._joint_build(caps, T_TRUE, BOARD, s)
    joint._joint_rings(J, caps, [ring_ids(c) for c in caps], s, 0.03)
    J.ring_mean_sigma_m = 0.01
    sig = {"image": 0.2, "plane": 0.01, "edge": 0.02, "corner": 0.03, "ring": 0.03}
    x = np.random.default_rng(0).normal(0, 0.01, 6 + 6 * len(caps) + J.n_ring)
    assert_jacobian_matches(J, sig, x)


def test_joint_jacobian_with_one_sigma_per_row_matches_finite_differences():
    caps = make_captures(3, seed=5, noise_m=0.003)
    J = joint._joint_build(caps, T_TRUE, BOARD, SolverSettings())
    rng = np.random.default_rng(1)
    n_img = 2 * BOARD.inner_corner_points().shape[0] * len(caps)
    sig = {
        "image": rng.uniform(0.1, 1.0, n_img),
        "plane": rng.uniform(0.005, 0.02, J.pts.shape[0]),
        "edge": rng.uniform(0.005, 0.02, J.edge.shape[0]),
        "corner": rng.uniform(0.01, 0.05, 3 * J.corners_l.shape[0]),
    }
    assert_jacobian_matches(J, sig, rng.normal(0, 0.01, 6 + 6 * len(caps)))


def assert_jacobian_matches(J, sig: dict, x: np.ndarray) -> None:
    """The joint problem's analytic Jacobian at ``x`` equals central differences."""

    def fun(v):
        raw = joint._joint_raw(v, J, CAMERA)
        return np.concatenate([raw[k] / sig[k] for k in joint.JOINT_TERMS if k in raw])

    analytic = joint._joint_jac(x, J, CAMERA, sig).toarray()
    numeric = np.empty_like(analytic)
    for j in range(x.size):
        d = np.zeros_like(x)
        d[j] = 1e-6
        numeric[:, j] = (fun(x + d) - fun(x - d)) / 2e-6
    assert analytic.shape == (fun(x).size, x.size)
    assert np.abs(analytic - numeric).max() < 1e-4 * np.abs(numeric).max()


def test_joint_refinement_recovers_ring_range_offsets():
    rng = np.random.default_rng(11)
    bias = rng.normal(0, 0.02, 8)  # a VLP-16's per-laser offsets are of this size
    caps = [biased(c, bias) for c in make_captures(12, seed=11)]
    start = make_transform(rotation_from_rpy(0.004, -0.003, 0.002) @ T_TRUE[:3, :3], T_TRUE[:3, 3])
    start[:3, 3] += [0.01, -0.01, 0.01]
    rings = [ring_ids(c) for c in caps]
    plain, _ = refine_joint(caps, start, CAMERA, BOARD)
    T, info = refine_joint(caps, start, CAMERA, BOARD, rings=rings)
    corr = np.array([info["ring_corrections_m"][k] for k in range(8)])
    assert np.abs(corr + bias).max() < 1e-3  # measured 1e-6
    dt, dr = transform_difference(T, T_TRUE)
    assert dt < 1e-3 and dr < 0.01
    assert dt < 0.2 * transform_difference(plain, T_TRUE)[0]
    assert all(0 < v < 0.01 for v in info["ring_std_m"].values())


def test_refine_joint_rejects_ring_arrays_of_other_captures():
    caps = make_captures(4, seed=3)
    with pytest.raises(ConfigError, match="refine_joint: 3 ring arrays for 4 captures"):
        refine_joint(caps, T_TRUE, CAMERA, BOARD, rings=[ring_ids(c) for c in caps[:3]])


def test_left_jacobian_small_angle_and_exp_derivative():
    from scipy.spatial.transform import Rotation

    assert np.allclose(joint._left_jacobian(np.zeros(3)), np.eye(3))
    phi = np.array([0.3, -0.2, 0.5])
    d = np.array([1e-6, 0, 0])
    # exp(phi + d) ~ exp([J_l d]x) exp(phi)
    R1 = Rotation.from_rotvec(phi + d).as_matrix() @ Rotation.from_rotvec(phi).as_matrix().T
    assert np.allclose(Rotation.from_matrix(R1).as_rotvec(), joint._left_jacobian(phi) @ d)
