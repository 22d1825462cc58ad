"""Synthetic board features of known geometry for the solver tests: a pinhole camera, a
true ``T_cam_lidar``, boards 2-4 m away with ideal (or noisy) image and LiDAR features, and
per-ring range biases."""

from __future__ import annotations

import numpy as np

from lidarcam.board import Board
from lidarcam.calibration.features import CaptureFeatures, ImageBoard, LidarBoard
from lidarcam.calibration.settings import SolverSettings
from lidarcam.camera import CameraModel
from lidarcam.geometry import invert_transform, make_transform, rotation_from_rpy, transform_points

BOARD = Board((5, 7), 0.095, (0.61, 0.85), (0.002, 0.0))
FIXED = SolverSettings(joint=False)  # the fixed-plane solver (the joint one: test_joint.py)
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
