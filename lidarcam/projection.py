"""LiDAR -> camera -> pixels.

Generic chain: ``CameraModel`` + ``T_cam_lidar``. The KITTI chain ``P2 . R0_rect .
Tr_velo_to_cam`` is the same thing once P2 is split into K and a translation
(:func:`camera_from_projection_matrix`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.errors import DataError
from lidarcam.geometry import as_points, check_transform, make_transform


@dataclass(frozen=True)
class Projection:
    """Points that land in the image.

    Attributes:
        uv: (M, 2) float64 pixel coordinates.
        depth: (M,) float64 z in the camera frame (metres).
        index: (M,) int64 indices into the cloud that was projected.
        points_cam: (M, 3) float64 the same points in the camera frame.
    """

    uv: np.ndarray
    depth: np.ndarray
    index: np.ndarray
    points_cam: np.ndarray

    def __len__(self) -> int:
        return int(self.index.shape[0])


def project_points(
    points_lidar: np.ndarray,
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    min_depth_m: float = 0.1,
) -> Projection:
    """Project LiDAR points into the image.

    Args:
        points_lidar: (N, >=3) float, LiDAR frame, metres (extra columns ignored).
        T_cam_lidar: (4, 4) LiDAR-to-camera transform.
        camera: intrinsics of the image.
        min_depth_m: points closer than this (z) are dropped.
    Returns:
        The points in front of the camera and inside the image, with their indices.
    """
    pts = as_points(points_lidar, "points_lidar")
    T_cam_lidar = check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4)
    return project_valid(pts, T_cam_lidar, camera, min_depth_m)


def project_valid(
    pts: np.ndarray, T_cam_lidar: np.ndarray, camera: CameraModel, min_depth_m: float = 0.1
) -> Projection:
    """:func:`project_points` on input already validated (no checks: for hot paths).

    Args:
        pts: (N, >=3) float32 or float64 finite LiDAR points (metres; extra columns
            ignored); float32 stays float32 through the transform.
        T_cam_lidar: (4, 4) float64 rigid transform (as :func:`check_transform` returns it).
        camera: intrinsics of the image.
        min_depth_m: points closer than this (z, metres) are dropped.
    """
    return _project(pts, T_cam_lidar, camera, min_depth_m, None)[0]


def project_with_beyond(
    pts: np.ndarray,
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    min_depth_m: float,
    rows: tuple[float, float],
) -> tuple[Projection, np.ndarray, np.ndarray]:
    """:func:`project_valid`, plus, from the same pass, the points in front of a
    distortion-free pinhole camera that project left or right of the image within ``rows``
    ((v_min, v_max) pixels, clipped to the image).

    Returns:
        (projection, uv (M, 2) float64 pixels, index (M,) int64 into ``pts``) — the last two
        with u and v as ``(K @ p) / z`` (a division by depth); empty for other camera models
        (their distortion is not defined past the image).
    """
    return _project(pts, T_cam_lidar, camera, min_depth_m, rows)


def _project(pts, T_cam_lidar, camera, min_depth_m, rows):
    """(Projection, beyond uv, beyond index) of :func:`project_with_beyond`; ``rows`` None:
    no beyond-border points (empty arrays)."""
    T_cam_lidar = T_cam_lidar.astype(pts.dtype)  # float32 sweeps stay float32
    if camera.model == "pinhole" and not camera.D.any():
        return _project_pinhole(pts, T_cam_lidar, camera, min_depth_m, rows)
    # Columns as contiguous arrays: elementwise work on them is several times faster than on
    # the strided columns of an (N, 3) array.
    x, y, z = (np.ascontiguousarray(pts[:, i]) for i in range(3))
    r0, r1, r = T_cam_lidar[0], T_cam_lidar[1], T_cam_lidar[2]
    zc = x * r[0] + y * r[1] + z * r[2] + r[3]
    front = np.flatnonzero(zc > min_depth_m)
    x, y, z, zc = (np.take(a, front) for a in (x, y, z, zc))
    xc = x * r0[0] + y * r0[1] + z * r0[2] + r0[3]
    yc = x * r1[0] + y * r1[1] + z * r1[2] + r1[3]
    points_cam = np.stack([xc, yc, zc], axis=1)
    uv, ok = camera.project(points_cam)
    ok &= camera.in_image(uv)
    ok = np.flatnonzero(ok)
    index = np.take(front, ok)
    projection = Projection(
        np.take(uv, ok, axis=0).astype(np.float64),
        np.take(zc, ok).astype(np.float64),
        index.astype(np.int64),
        np.take(points_cam, ok, axis=0).astype(np.float64),
    )
    return projection, np.zeros((0, 2)), np.zeros(0, np.int64)


def _homogeneous_pixels(pts: np.ndarray, M: np.ndarray) -> np.ndarray:
    """(3, N) rows ``u z``, ``v z``, ``z`` of ``M @ [p, 1]`` for every point: one matrix product
    (BLAS) over the whole cloud, the hot path of fusion. An (N, C > 3) cloud whose extra
    columns (intensity, ring, time) are finite is multiplied whole, by zero rows for them,
    instead of copying its first three columns."""
    C = pts.shape[1]
    A = M[:, :3]
    if C > 3 and pts.flags.c_contiguous:
        W = np.zeros((3, C), dtype=pts.dtype)
        W[:, :3] = A
        with np.errstate(invalid="ignore", over="ignore"):
            H = W @ pts.T
            finite = np.isfinite(H[2].sum())
        if finite:  # NaN/inf in an extra column: 0 * NaN is NaN
            H += M[:, 3:4]
            return H
    H = A @ np.ascontiguousarray(pts[:, :3]).T
    H += M[:, 3:4]
    return H


def _project_pinhole(pts, T_cam_lidar, camera, min_depth_m, rows):
    """:func:`_project` for a distortion-free pinhole camera: pixels from ``K [R | t]`` in
    one matrix product, the image test on every point, the rest on the points that pass."""
    K = camera.K.astype(pts.dtype)
    M = K @ T_cam_lidar[:3]
    uz, vz, zc = _homogeneous_pixels(pts, M)
    front = zc > min_depth_m
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # Every point at once (no gather of the points in front first): the points behind the
        # camera get meaningless u, never used.
        inv_z = 1.0 / zc
        u = uz * inv_z
        cols = np.flatnonzero(front & (u >= 0) & (u < camera.width))
        v = np.take(vz, cols) * np.take(inv_z, cols)
        in_rows = (v >= 0) & (v < camera.height)
        ok = cols[in_rows]
        beyond_uv, beyond_index = np.zeros((0, 2)), np.zeros(0, np.int64)
        if rows is not None:
            beyond_uv, beyond_index = _beyond(uz, vz, zc, u, inv_z, front, camera, rows)
    u_ok, v_ok = np.take(u, ok).astype(np.float64), v[in_rows].astype(np.float64)
    # The camera-frame points of those in the image: K^-1 [u, v, 1] z.
    z = np.take(zc, ok).astype(np.float64)
    Kd = camera.K
    yc = (v_ok - Kd[1, 2]) * z / Kd[1, 1]
    xc = ((u_ok - Kd[0, 2]) * z - Kd[0, 1] * yc) / Kd[0, 0]
    projection = Projection(
        np.stack([u_ok, v_ok], axis=1), z, ok.astype(np.int64), np.stack([xc, yc, z], axis=1)
    )
    return projection, beyond_uv, beyond_index


def _beyond(uz, vz, zc, u, inv_z, front, camera, rows):
    """The front points left or right of the image within ``rows``: (uv, index into the
    cloud), u and v as ``(K @ p) / z`` (a division, not the product by 1/z).
    ``uz, vz, zc, u, inv_z, front`` are per point of the cloud."""
    v_lo, v_hi = max(rows[0], 0.0), min(rows[1], camera.height)
    # A superset first (u and v by 1/z and by division differ by far less than a pixel) ...
    v = vz * inv_z
    near = np.flatnonzero(
        front & ((u < 1.0) | (u >= camera.width - 1.0)) & (v >= v_lo - 1.0) & (v <= v_hi + 1.0)
    )
    z_near = np.take(zc, near)
    u_b = np.take(uz, near) / z_near
    v_b = np.take(vz, near) / z_near
    # ... then exactly the test on the divided u and v.
    ok = ((u_b < 0) | (u_b >= camera.width)) & (v_b >= v_lo) & (v_b <= v_hi)
    uv = np.stack([u_b[ok], v_b[ok]], axis=1).astype(np.float64)
    return uv, near[ok].astype(np.int64)


def camera_from_projection_matrix(P: np.ndarray, width: int, height: int):
    """Split a rectified projection matrix ``P = K [I | t]`` (KITTI P0..P3).

    Returns:
        (camera, T_cam_ref): a distortion-free pinhole ``CameraModel`` with K, and the 4x4
        translation from the rectified reference frame (KITTI ``cam0_rect``) into this
        camera's frame.
    """
    P = np.asarray(P, dtype=np.float64)
    if P.shape != (3, 4):
        raise DataError(f"projection matrix: expected shape (3, 4), got {P.shape}")
    K = P[:, :3].copy()
    if abs(K[1, 0]) > 1e-9 or abs(K[2, 0]) > 1e-9 or abs(K[2, 1]) > 1e-9:
        raise DataError("projection matrix: left 3x3 is not upper triangular (not rectified)")
    t = np.linalg.solve(K, P[:, 3])
    return CameraModel.pinhole(K, width, height), make_transform(np.eye(3), t)
