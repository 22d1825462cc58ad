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
from lidarcam.jit import njit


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
    finite_name: str | None = None,
) -> tuple[Projection, np.ndarray, np.ndarray]:
    """:func:`project_valid`, plus, from the same pass, the points in front of a
    distortion-free pinhole camera that project left or right of the image within ``rows``
    ((v_min, v_max) pixels, clipped to the image).

    ``finite_name``: the points' x, y, z are checked finite here (in the pinhole camera's
    pass, at no extra pass over the cloud), a DataError naming them so when not; None: they
    were checked before (:func:`lidarcam.geometry.as_points`).

    Returns:
        (projection, uv (M, 2) float64 pixels, index (M,) int64 into ``pts``) — the last two
        with u and v as ``(K @ p) / z`` (a division by depth); empty for other camera models
        (their distortion is not defined past the image).
    """
    if finite_name is not None and not (camera.model == "pinhole" and not camera.D.any()):
        as_points(pts, finite_name)  # the other models' path has no pass of its own for it
    projection, beyond_uv, beyond_index, n_bad = _project(
        pts, T_cam_lidar, camera, min_depth_m, rows
    )
    if finite_name is not None and n_bad:
        raise DataError(f"{finite_name}: {n_bad} points have NaN/inf coordinates")
    return projection, beyond_uv, beyond_index


def _project(pts, T_cam_lidar, camera, min_depth_m, rows):
    """(Projection, beyond uv, beyond index, number of points whose x, y, z are not all
    finite: counted by the pinhole pass, 0 otherwise) of :func:`project_with_beyond`;
    ``rows`` None: no beyond-border points (empty arrays)."""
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
    return projection, np.zeros((0, 2)), np.zeros(0, np.int64), 0


def _project_pinhole(pts, T_cam_lidar, camera, min_depth_m, rows):
    """:func:`_project` for a distortion-free pinhole camera: pixels from ``K [R | t]`` in
    one compiled pass over the cloud (in the cloud's float type: float32 sweeps stay
    float32 up to the pixels, as the matrix product did)."""
    K = camera.K.astype(pts.dtype)
    M = np.ascontiguousarray(K @ T_cam_lidar[:3])
    v_lo, v_hi = (1.0, 0.0) if rows is None else (max(rows[0], 0.0), min(rows[1], camera.height))
    Kd = camera.K
    ok, uv, z, points_cam, beyond_index, beyond_uv, n_bad = _pinhole_pass(
        pts,
        M,
        pts.dtype.type(min_depth_m),
        float(camera.width),
        float(camera.height),
        float(v_lo),
        float(v_hi),
        np.array([Kd[0, 0], Kd[0, 1], Kd[0, 2], Kd[1, 1], Kd[1, 2]]),
    )
    projection = Projection(uv, z, ok, points_cam)
    return projection, beyond_uv, beyond_index, n_bad


@njit
def _pinhole_pass(pts, M, min_depth, width, height, v_lo, v_hi, k):
    """One pass over the (N, >=3) cloud: ``M @ [p, 1]`` per point, its pixel ``(u z, v z) * (1
    / z)``, the image test; for the points in front that fall left or right of the image
    with ``v_lo <= v <= v_hi``, u and v by a division (none when ``v_lo > v_hi``). A second
    pass fills the outputs, sized by the first (no cloud-sized buffers to fault in).

    Returns (index (M,) int64, uv (M, 2), z (M,), camera-frame points (M, 3) as ``K^-1 [u,
    v, 1] z``, beyond index (B,) int64, beyond uv (B, 2), float64; the number of points
    whose x, y, z are not all finite, skipped)."""
    n = pts.shape[0]
    one = pts.dtype.type(1.0)
    where = np.zeros(n, np.uint8)  # 1: in the image, 2: past a side border
    m, nb, n_bad = 0, 0, 0
    for i in range(n):
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            n_bad += 1
            continue
        zc = x * M[2, 0] + y * M[2, 1] + z * M[2, 2] + M[2, 3]
        if not zc > min_depth:
            continue
        uz = x * M[0, 0] + y * M[0, 1] + z * M[0, 2] + M[0, 3]
        vz = x * M[1, 0] + y * M[1, 1] + z * M[1, 2] + M[1, 3]
        inv_z = one / zc
        u = uz * inv_z
        v = vz * inv_z
        if u >= 0 and u < width and v >= 0 and v < height:
            where[i] = 1
            m += 1
        elif (u < 1.0 or u >= width - 1.0) and v >= v_lo - 1.0 and v <= v_hi + 1.0:
            # a superset first (u and v by 1/z and by division differ by far less than a
            # pixel), then exactly the test on the divided u and v
            ub, vb = uz / zc, vz / zc
            if (ub < 0 or ub >= width) and vb >= v_lo and vb <= v_hi:
                where[i] = 2
                nb += 1
    index = np.empty(m, np.int64)
    o_uv = np.empty((m, 2))
    o_z = np.empty(m)
    o_pc = np.empty((m, 3))
    b_index = np.empty(nb, np.int64)
    b_uv = np.empty((nb, 2))
    m, nb = 0, 0
    for i in range(n):
        if where[i] == 0:
            continue
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        zc = x * M[2, 0] + y * M[2, 1] + z * M[2, 2] + M[2, 3]
        uz = x * M[0, 0] + y * M[0, 1] + z * M[0, 2] + M[0, 3]
        vz = x * M[1, 0] + y * M[1, 1] + z * M[1, 2] + M[1, 3]
        if where[i] == 1:
            inv_z = one / zc
            ud, vd, zd = np.float64(uz * inv_z), np.float64(vz * inv_z), np.float64(zc)
            yc = (vd - k[4]) * zd / k[3]
            o_uv[m, 0], o_uv[m, 1], o_z[m] = ud, vd, zd
            o_pc[m, 0] = ((ud - k[2]) * zd - k[1] * yc) / k[0]
            o_pc[m, 1], o_pc[m, 2] = yc, zd
            index[m] = i
            m += 1
        else:
            b_uv[nb, 0], b_uv[nb, 1] = np.float64(uz / zc), np.float64(vz / zc)
            b_index[nb] = i
            nb += 1
    return index, o_uv, o_z, o_pc, b_index, b_uv, n_bad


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
