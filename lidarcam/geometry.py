"""Rigid transforms and rotations.

Transforms are 4x4 homogeneous float64 arrays named ``T_<to>_<from>``:
``p_cam = T_cam_lidar @ p_lidar``. Rotations are 3x3 orthonormal with det +1.
"""

from __future__ import annotations

import numpy as np

from lidarcam.errors import DataError


def as_points(
    points: np.ndarray, name: str = "points", min_cols: int = 3, check_finite: bool = True
) -> np.ndarray:
    """Validate an (N, >=3) finite array of points.

    float32 input stays float32 (KITTI sweeps are stored so; projecting them in float32 is
    exact to micrometres and twice as fast); anything else becomes float64.
    ``check_finite=False``: the shape and type only (a caller whose own pass over the points
    checks them, e.g. :func:`lidarcam.projection.project_with_beyond`).
    """
    arr = np.asarray(points)
    if arr.dtype != np.float32:
        arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < min_cols:
        raise DataError(f"{name}: expected an (N, {min_cols}) array, got shape {arr.shape}")
    # Whole array first, by its sum of squares (one BLAS pass, no (N, C) temporary: NaN and
    # inf propagate, and only values beyond ~1e19 could overflow it); only when that is not
    # finite look at x, y, z alone.
    flat = arr.reshape(-1) if arr.flags.c_contiguous else None
    if (
        check_finite
        and arr.size
        and not (flat is not None and _finite_dot(flat))
        and not (np.isfinite(arr[:, :3]).all())
    ):
        raise DataError(
            f"{name}: {int((~np.isfinite(arr[:, :3])).any(axis=1).sum())} points "
            "have NaN/inf coordinates"
        )
    return arr


def _finite_dot(flat: np.ndarray) -> bool:
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.isfinite(np.dot(flat, flat)))


def check_rotation(R: np.ndarray, name: str = "rotation", tol: float = 1e-6) -> np.ndarray:
    """Validate a 3x3 rotation matrix (orthonormal, det +1)."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise DataError(f"{name}: expected a 3x3 rotation, got shape {R.shape}")
    if not np.isfinite(R).all():
        raise DataError(f"{name}: rotation has NaN/inf entries")
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > tol or np.linalg.det(R) < 0:
        raise DataError(
            f"{name}: not a rotation (|R R^T - I| = {err:.2e}, det = {np.linalg.det(R):.4f})"
        )
    return R


_VALID_TRANSFORMS: set[tuple[bytes, float]] = set()  # the last few that passed


def check_transform(T: np.ndarray, name: str = "transform", tol: float = 1e-6) -> np.ndarray:
    """Validate a 4x4 rigid transform and return it as float64.

    A transform whose 16 values passed before with this ``tol`` is not checked again (a
    sequence's frames share their extrinsic: the checks cost more than a frame's
    transform of its points)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise DataError(f"{name}: expected a 4x4 transform, got shape {T.shape}")
    key = (T.tobytes(), tol)
    if key in _VALID_TRANSFORMS:
        return T
    if not np.isfinite(T).all():
        raise DataError(f"{name}: transform has NaN/inf entries")
    if np.abs(T[3] - [0, 0, 0, 1]).max() > tol:
        raise DataError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    check_rotation(T[:3, :3], name, tol)
    if len(_VALID_TRANSFORMS) >= 64:
        _VALID_TRANSFORMS.clear()
    _VALID_TRANSFORMS.add(key)
    return T


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 transform from a 3x3 rotation and a 3-vector translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform: ``T_b_a`` from ``T_a_b``."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def transform_points(T_to_from: np.ndarray, points_from: np.ndarray) -> np.ndarray:
    """Apply ``T_to_from`` to (N, 3) points; returns (N, 3) float64."""
    pts = np.asarray(points_from, dtype=np.float64)
    out = np.empty((pts.shape[0], 3))
    # Column-wise: a (N, 3) @ (3, 3) product through BLAS is several times slower here.
    for i in range(3):
        R_i = T_to_from[i]
        out[:, i] = pts[:, 0] * R_i[0] + pts[:, 1] * R_i[1] + pts[:, 2] * R_i[2] + R_i[3]
    return out


def dot3(points: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N,) ``points[:, :3] @ v`` without BLAS (whose threads cost more than they save on
    arrays this size, and contend with the caller's own threads)."""
    return points[:, 0] * v[0] + points[:, 1] * v[1] + points[:, 2] * v[2]


def _rotation():
    """scipy's Rotation, imported on first use (scipy is slow to import; ``lidarcam --help``
    imports this module)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (ROS / URDF convention, radians)."""
    return _rotation().from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def rpy_from_rotation(R: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] (radians) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    yaw, pitch, roll = _rotation().from_matrix(R).as_euler("ZYX")
    return np.array([roll, pitch, yaw])


def quat_xyzw_from_rotation(R: np.ndarray) -> np.ndarray:
    return _rotation().from_matrix(R).as_quat()


def rotation_from_quat_xyzw(q: np.ndarray) -> np.ndarray:
    return _rotation().from_quat(np.asarray(q, dtype=np.float64)).as_matrix()


def rotation_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    return _rotation().from_rotvec(np.asarray(rotvec, dtype=np.float64).reshape(3)).as_matrix()


def rotvec_from_rotation(R: np.ndarray) -> np.ndarray:
    return _rotation().from_matrix(R).as_rotvec()


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (degrees) of the relative rotation between two rotations."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def transform_difference(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(translation difference in metres, rotation difference in degrees) of two transforms."""
    return (
        float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])),
        rotation_angle_deg(T_a[:3, :3], T_b[:3, :3]),
    )
