"""Extrinsic solver on synthetic board features built from known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.board import Board
from lidarcam.calibration.capture_errors import capture_error, leave_one_out, match_corners
from lidarcam.calibration.extrinsic import (
    CaptureFeatures,
    SolverSettings,
    diversity_warning,
    initial_estimate,
    solve_extrinsic,
    solve_planes_reference,
)
from lidarcam.calibration.features import ImageBoard, LidarBoard
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError, ConfigError
from lidarcam.geometry import (
    invert_transform,
    make_transform,
    rotation_from_rpy,
    transform_difference,
    transform_points,
)

BOARD = Board((5, 7), 0.095, (0.61, 0.85), (0.002, 0.0))
FIXED = SolverSettings(joint=False)  # the fixed-plane solver (the joint one has its own test)
CAMERA = CameraModel.pinhole([[1000, 0, 960], [0, 1000, 600], [0, 0, 1]], 1920, 1200)
# camera frame (z forward) from a LiDAR frame (x forward, z up), 10 cm offset, small tilt
T_TRUE = make_transform(
    np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]]) @ rotation_from_rpy(0.01, -0.02, 0.015),
    [0.05, -0.12, -0.08],
)


def board_pose(rng, tilt_deg: float = 30.0, parallel: bool = False) -> np.ndarray:
    """T_cam_board: board 2-4 m in front of the camera, facing it, tilted randomly."""
    tilt = np.radians(tilt_deg)
    roll, pitch, yaw = (0.0, 0.0, 0.0) if parallel else rng.uniform(-tilt, tilt, 3)
    # board z points away from the camera: board frame = camera frame rotated by rpy
    R = rotation_from_rpy(roll, pitch, yaw)
    t = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(2.0, 4.0)])
    if parallel:
        t[2] = 3.0 + rng.uniform(-0.5, 0.5)
    return make_transform(R, t)


def make_capture(rng, T_cam_board, T_cam_lidar=T_TRUE, noise_m=0.0, n_rings=8, cid="c"):
    """ImageBoard and LidarBoard of one board pose, with range-like noise on the points."""
    outer = BOARD.outer_corner_points()
    corners_cam = transform_points(T_cam_board, outer)
    normal_cam = -T_cam_board[:3, 2]
    center_cam = transform_points(T_cam_board, BOARD.board_center[None])[0]
    uv, _ = CAMERA.project(transform_points(T_cam_board, BOARD.inner_corner_points()))
    image = ImageBoard(uv, T_cam_board, normal_cam, center_cam, corners_cam, 0.2)
    T_lidar_board = invert_transform(T_cam_lidar) @ T_cam_board
    w, h = BOARD.board_size_m
    c = BOARD.board_center
    ys = np.linspace(-h / 2 + 0.03, h / 2 - 0.03, n_rings)
    grid = []
    edges = []
    for y in ys:
        xs = np.linspace(-w / 2, w / 2, 40)
        grid += [[c[0] + x, c[1] + y, 0.0] for x in xs[1:-1]]
        edges += [[c[0] + xs[0], c[1] + y, 0.0], [c[0] + xs[-1], c[1] + y, 0.0]]
    pts = transform_points(T_lidar_board, np.array(grid + edges))
    if noise_m:
        rays = pts / np.linalg.norm(pts, axis=1, keepdims=True)
        pts = pts + rays * rng.normal(0, noise_m, (len(pts), 1))
    edge_pts = pts[len(grid) :]
    board_pts = pts
    R_lb = T_lidar_board[:3, :3]
    normal_l = -R_lb[:, 2]
    corners_l = transform_points(T_lidar_board, outer)
    if noise_m:
        corners_l = corners_l + rng.normal(0, noise_m, (4, 3))
        # a plane fit on noisy points: re-fit the normal
        centred = board_pts - board_pts.mean(0)
        n = np.linalg.svd(centred)[2][-1]
        normal_l = n if n @ -board_pts.mean(0) > 0 else -n
    lidar = LidarBoard(
        board_pts,
        normal_l,
        transform_points(T_lidar_board, c[None])[0],
        corners_l[[2, 3, 0, 1]],  # some other cyclic start: the solver must match
        edge_pts,
        n_rings,
        noise_m,
    )
    return CaptureFeatures(cid, image, lidar)


def make_captures(n, seed=0, noise_m=0.0, **kw):
    rng = np.random.default_rng(seed)
    return [
        make_capture(rng, board_pose(rng, **kw), noise_m=noise_m, cid=f"pose{i + 1}")
        for i in range(n)
    ]


def test_match_corners_finds_cyclic_order():
    a = np.arange(12.0).reshape(4, 3) ** 1.5
    for order in ([1, 2, 3, 0], [3, 2, 1, 0], [2, 1, 0, 3]):
        assert np.allclose(match_corners(a[order], a), a)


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


def test_settings_validated():
    with pytest.raises(ConfigError, match="min_captures"):
        SolverSettings(min_captures=2)
    with pytest.raises(ConfigError, match="loss"):
        SolverSettings(loss="l3")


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


# --------------------------------------------------------------------------- ring corrections
def ring_ids(cap, n_rings=8):
    """Ring of every board point and edge point of a :func:`make_capture` capture."""
    n_grid = len(cap.lidar.points) - 2 * n_rings
    per_ring = n_grid // n_rings
    return np.r_[np.arange(n_grid) // per_ring, np.arange(2 * n_rings) // 2], (
        np.arange(2 * n_rings) // 2
    )


def biased(cap, bias):
    """The capture with each ring's ranges off by ``bias[ring]`` (corners by the mean)."""
    pr, er = ring_ids(cap)
    li = cap.lidar

    def move(p, b):
        return p + b[:, None] * p / np.linalg.norm(p, axis=1, keepdims=True)

    lidar = LidarBoard(
        move(li.points, bias[pr]),
        li.normal_lidar,
        li.center_lidar,
        move(li.corners_lidar, np.full(4, bias[pr].mean())),
        move(li.edge_points, bias[er]),
        li.n_rings,
        li.fit_rms_m,
    )
    return CaptureFeatures(cap.id, cap.image, lidar)


def test_joint_jacobian_matches_finite_differences():
    from lidarcam.calibration import joint as ex

    caps = make_captures(4, seed=3, noise_m=0.003)
    s = SolverSettings()
    J = ex._joint_build(caps, T_TRUE, BOARD, s)
    ex._joint_rings(J, caps, [ring_ids(c) for c in caps], s, 0.03)
    J.ring_mean_sigma_m = 0.01
    sig = {"image": 0.2, "plane": 0.01, "edge": 0.02, "corner": 0.03, "ring": 0.03}
    x = np.random.default_rng(0).normal(0, 0.01, 6 + 6 * len(caps) + J.n_ring)

    def fun(v):
        raw = ex._joint_raw(v, J, CAMERA)
        return np.concatenate([raw[k] / sig[k] for k in ex.JOINT_TERMS if k in raw])

    analytic = ex._joint_jac(x, J, CAMERA, sig).toarray()
    numeric = np.empty_like(analytic)
    for j in range(x.size):
        d = np.zeros_like(x)
        d[j] = 1e-6
        numeric[:, j] = (fun(x + d) - fun(x - d)) / 2e-6
    assert analytic.shape == (fun(x).size, x.size)
    assert np.abs(analytic - numeric).max() < 1e-4 * np.abs(numeric).max()


def test_joint_refinement_recovers_ring_range_offsets():
    from lidarcam.calibration.joint import refine_joint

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


def test_jackknife_covariance_of_known_spread():
    from lidarcam.calibration.extrinsic import jackknife_covariance

    rng = np.random.default_rng(4)
    shifts = rng.normal(0, 0.01, (40, 3))
    fits = [make_transform(T_TRUE[:3, :3], T_TRUE[:3, 3] + d) for d in shifts]
    C = jackknife_covariance(T_TRUE, fits)
    d = shifts - shifts.mean(0)
    assert np.allclose(C[3:, 3:], 39 / 40 * d.T @ d) and np.allclose(C[:3, :3], 0, atol=1e-20)
    with pytest.raises(ConfigError, match="needs >= 2"):
        jackknife_covariance(T_TRUE, fits[:1])
