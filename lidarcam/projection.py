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
from lidarcam.geometry import as_points, check_transform, make_transform, transform_points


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
    r = T_cam_lidar[2]
    z = pts[:, 0] * r[0] + pts[:, 1] * r[1] + pts[:, 2] * r[2] + r[3]
    front = np.flatnonzero(z > min_depth_m)
    points_cam = transform_points(T_cam_lidar, pts[front])
    uv, ok = camera.project(points_cam)
    ok &= camera.in_image(uv)
    index = front[ok]
    return Projection(uv[ok], points_cam[ok, 2], index.astype(np.int64), points_cam[ok])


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
