"""Projection of LiDAR points into an image: the fast pinhole path, the distorted path,
the KITTI projection-matrix split."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.camera import CameraModel
from lidarcam.errors import DataError
from lidarcam.geometry import make_transform, rotation_from_rotvec, transform_points
from lidarcam.projection import (
    camera_from_projection_matrix,
    project_points,
    project_valid,
    project_with_beyond,
)

# LiDAR x forward, y left, z up -> camera x right, y down, z forward.
R_CAM_LIDAR = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])
PINHOLE = CameraModel.pinhole([[800, 0, 640], [0, 800, 240], [0, 0, 1]], 1280, 480)


def lidar_points(rng, n=3000):
    """(n, 3) points around the sensor, ahead and behind, metres."""
    return np.column_stack(
        [rng.uniform(-30, 60, n), rng.uniform(-20, 20, n), rng.uniform(-2, 2, n)]
    )


def test_projection_indices_and_kitti_split(rng):
    P = np.array([[700.0, 0, 600, 45.0], [0, 700, 180, -0.3], [0, 0, 1, 0.005]])
    cam, T_cam_ref = camera_from_projection_matrix(P, 1242, 375)
    pts = np.column_stack(
        [rng.uniform(-20, 20, 2000), rng.uniform(-2, 2, 2000), rng.uniform(-10, 60, 2000)]
    )
    proj = project_points(pts, T_cam_ref, cam)
    h = np.hstack([pts, np.ones((len(pts), 1))]) @ P.T
    expected = h[:, :2] / h[:, 2:3]
    np.testing.assert_allclose(proj.uv, expected[proj.index], atol=1e-9)
    inside = (
        (h[:, 2] > 0.1)
        & (expected[:, 0] >= 0)
        & (expected[:, 0] < 1242)
        & (expected[:, 1] >= 0)
        & (expected[:, 1] < 375)
    )
    assert set(proj.index.tolist()) == set(np.flatnonzero(inside).tolist())
    with pytest.raises(DataError, match=r"points_lidar: expected an \(N, 3\) array"):
        project_points(np.zeros((5, 2)), T_cam_ref, cam)


def test_distorted_path_matches_the_camera_model(rng):
    """With distortion, projection is the camera model's on the points in the camera frame."""
    camera = CameraModel.from_dict(
        {
            "width": 1280,
            "height": 480,
            "distortion_model": "plumb_bob",
            "K": [800, 0, 640, 0, 800, 240, 0, 0, 1],
            "D": [-0.2, 0.05, 0.001, -0.001, 0.0],
        }
    )
    T = make_transform(R_CAM_LIDAR @ rotation_from_rotvec([0.01, -0.02, 0.0]), [0.0, -0.1, -0.2])
    pts = lidar_points(rng)
    proj = project_points(pts, T, camera)
    assert len(proj) > 100
    cam_pts = transform_points(T, pts)
    np.testing.assert_allclose(proj.points_cam, cam_pts[proj.index], atol=1e-9)
    np.testing.assert_allclose(proj.depth, cam_pts[proj.index, 2], atol=1e-9)
    uv, ok = camera.project(cam_pts[proj.index])
    assert ok.all() and camera.in_image(uv).all()
    np.testing.assert_allclose(proj.uv, uv, atol=1e-9)


def test_min_depth_and_float32_sweeps(rng):
    T = make_transform(R_CAM_LIDAR, [0.0, 0.0, 0.0])
    pts = lidar_points(rng)
    near = project_points(pts, T, PINHOLE, min_depth_m=0.1)
    far = project_points(pts, T, PINHOLE, min_depth_m=20.0)
    assert set(far.index.tolist()) < set(near.index.tolist())
    assert far.depth.min() > 20.0
    single = project_points(pts.astype(np.float32), T, PINHOLE)
    assert single.uv.dtype == np.float64 and single.index.dtype == np.int64
    np.testing.assert_allclose(single.uv, near.uv[np.isin(near.index, single.index)], atol=1e-3)


def test_project_valid_is_project_points_without_the_checks(rng):
    T = make_transform(R_CAM_LIDAR, [0.1, -0.1, -0.2])
    pts = np.column_stack([lidar_points(rng), rng.uniform(0, 1, 3000)])  # extra column
    checked = project_points(pts, T, PINHOLE)
    fast = project_valid(pts, T, PINHOLE)
    np.testing.assert_array_equal(fast.index, checked.index)
    np.testing.assert_array_equal(fast.uv, checked.uv)


def test_extra_columns_change_no_pixel(rng):
    """An (N, 4) sweep is projected whole (its extra column times zero); a NaN or inf in that
    column (an intensity the driver left out) falls back to the x, y, z columns alone."""
    T = make_transform(R_CAM_LIDAR, [0.1, -0.1, -0.2])
    xyz = lidar_points(rng).astype(np.float32)
    plain = project_valid(xyz, T, PINHOLE)
    assert len(plain) > 100
    for extra in (rng.uniform(0, 1, len(xyz)), np.full(len(xyz), np.nan)):
        cloud = np.column_stack([xyz, extra.astype(np.float32)])
        cloud[::7, 3] = np.inf if np.isnan(extra[0]) else cloud[::7, 3]
        proj = project_valid(cloud, T, PINHOLE)
        np.testing.assert_array_equal(proj.index, plain.index)
        np.testing.assert_allclose(proj.uv, plain.uv, atol=1e-3)


def test_bad_transform_and_projection_matrix():
    with pytest.raises(DataError, match=r"T_cam_lidar: expected a 4x4 transform"):
        project_points(np.zeros((5, 3)), np.eye(3), PINHOLE)
    with pytest.raises(DataError, match=r"projection matrix: expected shape \(3, 4\)"):
        camera_from_projection_matrix(np.eye(3), 10, 10)
    P = np.array([[700.0, 0, 600, 0], [5.0, 700, 180, 0], [0, 0, 1, 0]])
    with pytest.raises(DataError, match="not upper triangular"):
        camera_from_projection_matrix(P, 10, 10)


def test_project_with_beyond_adds_the_points_past_the_side_borders(rng):
    T = make_transform(R_CAM_LIDAR, [0.1, -0.1, -0.2])
    pts = lidar_points(rng).astype(np.float32)
    skewed = CameraModel.pinhole([[800, 3, 640], [0, 800, 240], [0, 0, 1]], 1280, 480)
    for camera in (PINHOLE, skewed):
        proj, uv, index = project_with_beyond(pts, T, camera, 0.1, (100.0, 300.0))
        plain = project_valid(pts, T, camera)
        for name in ("uv", "depth", "index", "points_cam"):
            assert np.array_equal(getattr(proj, name), getattr(plain, name))  # bit for bit
        cam = transform_points(T, pts.astype(np.float64))
        h = cam @ camera.K.T
        u, v = h[:, 0] / h[:, 2], h[:, 1] / h[:, 2]
        past = (cam[:, 2] > 0.1) & ((u < 0) | (u >= 1280)) & (v >= 100) & (v <= 300)
        np.testing.assert_array_equal(index, np.flatnonzero(past))
        np.testing.assert_allclose(uv, np.column_stack([u, v])[past], rtol=1e-5, atol=1e-3)
    distorted = CameraModel.pinhole(PINHOLE.K, 1280, 480, [0.1, 0, 0, 0, 0])
    _, uv, index = project_with_beyond(pts, T, distorted, 0.1, (0.0, 480.0))
    assert uv.shape == (0, 2) and index.shape == (0,)
