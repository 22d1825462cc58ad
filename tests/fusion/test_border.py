"""Boxes cut by the image border: which sides, the points past it, the object followed there."""

from __future__ import annotations

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.fusion.border import border_sides, extend_past_border
from lidarcam.projection import project_with_beyond

CAMERA = CameraModel.pinhole([[500, 0, 320], [0, 500, 240], [0, 0, 1]], 640, 480)


def test_border_sides():
    assert border_sides((0.0, 10, 100, 200), CAMERA) == (True, False)
    assert border_sides((300, 10, 639.5, 200), CAMERA) == (False, True)
    assert border_sides((50, 10, 100, 200), CAMERA) == (False, False)
    assert border_sides((1.0, 10, 639.0, 200), CAMERA) == (True, True)


def test_points_past_the_border_in_front_only():
    # Camera frame = LiDAR frame here: x right, y down, z forward.
    points = np.array(
        [
            [0.0, 0.0, 10.0],  # centre of the image: not past the border
            [-10.0, 0.0, 5.0],  # far left of the image, in front
            [10.0, 0.0, 5.0],  # far right
            [-10.0, 0.0, -5.0],  # behind the camera
            [-10.0, 20.0, 5.0],  # left, but below the image rows
        ]
    )
    rows = (0.0, float(CAMERA.height))
    _, uv, index = project_with_beyond(points, np.eye(4), CAMERA, 0.1, rows)
    assert index.tolist() == [1, 2]
    assert uv[0, 0] < 0 and uv[1, 0] >= CAMERA.width
    distorted = CameraModel.pinhole(CAMERA.K, 640, 480, D=[0.01, 0, 0, 0, 0])
    assert project_with_beyond(points, np.eye(4), distorted, 0.1, rows)[2].size == 0


def test_extend_past_border_takes_the_same_object_only():
    """A wall-like object whose left part lies past the image's left edge: its points there are
    taken (same cluster, in the box's rows), a farther wall past the edge is not."""
    rng = np.random.default_rng(3)
    inside = np.column_stack(
        [rng.uniform(0.0, 1.0, 200), rng.uniform(-0.5, 0.5, 200), np.full(200, 5.0)]
    )
    past_own = np.column_stack(
        [rng.uniform(-2.0, 0.0, 200), rng.uniform(-0.5, 0.5, 200), np.full(200, 5.0)]
    )
    past_far = np.column_stack(
        [rng.uniform(-9.0, -7.0, 50), rng.uniform(-0.5, 0.5, 50), np.full(50, 30.0)]
    )
    beyond = np.vstack([past_own, past_far])
    uv = np.column_stack([np.full(len(beyond), -10.0), np.full(len(beyond), 240.0)])
    box = (0.0, 200.0, 100.0, 280.0)

    def cluster(q):
        return np.floor(q[:, 2] / 5.0).astype(np.int64)  # by depth: 5 m apart = two objects

    more = extend_past_border(inside, beyond, uv, box, CAMERA, 4.0, cluster)
    assert set(more.tolist()) == set(range(200))
    assert (
        extend_past_border(inside, beyond, uv, (50.0, 200, 100, 280), CAMERA, 4.0, cluster).size
        == 0
    )


def test_the_projection_pass_finds_the_same_points_past_the_border(rng):
    """fuse_boxes takes the points past the border from the projection's pass
    (project_with_beyond): the points and pixels of a direct computation
    (beyond_border_reference: (K @ p) / z of every point in front), to float32 rounding."""
    points = np.column_stack(
        [rng.uniform(-20, 20, 4000), rng.uniform(-3, 3, 4000), rng.uniform(-5, 40, 4000)]
    ).astype(np.float32)
    for rows in ((0.0, 480.0), (120.0, 200.0), (-50.0, 90.0)):
        expected_uv, expected_index = beyond_border_reference(points, np.eye(4), CAMERA, 0.1, rows)
        _, uv, index = project_with_beyond(points, np.eye(4), CAMERA, 0.1, rows)
        assert expected_index.size > 0
        assert np.array_equal(index, expected_index)
        np.testing.assert_allclose(uv, expected_uv, rtol=1e-6, atol=1e-3)


def beyond_border_reference(
    pts: np.ndarray,
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    min_depth_m: float,
    rows: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The reference for project_with_beyond (fusion's own implementation until it moved
    into the projection pass): the (N, 3) LiDAR points in front of a distortion-free
    pinhole camera that project left or right of the image, within its rows (or within
    ``rows``: (v_min, v_max) pixels).

    Returns:
        (uv (M, 2) float64 pixels, index (M,) int64 into ``pts``); empty for other camera
        models (their distortion is not defined past the image).
    """
    if camera.model != "pinhole" or camera.D.any():
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    x, y, z = (np.ascontiguousarray(pts[:, i]) for i in range(3))  # float32 stays float32
    T = T_cam_lidar.astype(pts.dtype)
    r0, r1, r2 = T[0], T[1], T[2]
    zc = x * r2[0] + y * r2[1] + z * r2[2] + r2[3]
    front = np.flatnonzero(zc > min_depth_m)
    x, y, z, zc = x[front], y[front], z[front], zc[front]
    xc = x * r0[0] + y * r0[1] + z * r0[2] + r0[3]
    yc = x * r1[0] + y * r1[1] + z * r1[2] + r1[3]
    K = camera.K
    u = (K[0, 0] * xc + K[0, 1] * yc) / zc + K[0, 2]
    v = K[1, 1] * yc / zc + K[1, 2]
    v_lo, v_hi = (0.0, camera.height) if rows is None else rows
    ok = ((u < 0) | (u >= camera.width)) & (v >= max(v_lo, 0.0)) & (v <= min(v_hi, camera.height))
    return np.stack([u[ok], v[ok]], axis=1).astype(np.float64), front[ok].astype(np.int64)
