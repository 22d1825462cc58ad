"""Motion compensation ("de-skewing") of LiDAR sweeps.

A spinning LiDAR takes a whole revolution (50-100 ms) to fire one sweep; on a moving plate
every point is measured from a different pose, so a sweep stamped at one time is bent by
the motion (1.5 m at 15 m/s over 100 ms). De-skewing moves every point into the LiDAR frame
at one reference time (the camera's exposure):

    p_ref = T_world_lidar(t_ref)^-1 @ T_world_lidar(t_i) @ p_i

Per-point times :func:`point_times_s` come from the cloud's time field (Velodyne ``time``
float32 s from the stamp, Ouster ``t`` uint32 ns from the stamp, Hesai / Livox
``timestamp`` float64 absolute, ``time_sec`` + ``time_nsec`` absolute, Argoverse
``offset_ns``), else :func:`point_times_from_azimuth` spreads the sweep's start..end stamps
over the azimuth. The motion (``T_world_body(t)``) is any callable of times:
:class:`~lidarcam.datasets.recordings.motion.PoseTrajectory` (IMU / odometry stream),
:class:`~lidarcam.datasets.recordings.motion.ConstantVelocity` (LiDAR odometry).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping

import numpy as np

from lidarcam.errors import DataError
from lidarcam.geometry import as_points, check_transform, invert_transform

__all__ = [
    "RELATIVE_TIME_FIELDS",
    "deskew_sweep",
    "point_times_from_azimuth",
    "point_times_s",
    "time_field_name",
]

log = logging.getLogger(__name__)

# Per-point time fields, by name: (scale to seconds, absolute?). A relative field counts
# from the message stamp. ``timestamp`` is absolute seconds (Hesai) or nanoseconds (Livox
# drivers): told apart by magnitude.
RELATIVE_TIME_FIELDS = {
    "time": 1.0,  # Velodyne, RoboSense (ROS drivers): float32 s
    "t": 1e-9,  # Ouster: uint32 ns
    "offset_ns": 1e-9,  # Argoverse 2
    "time_offset": 1e-9,
    "offset_time": 1e-9,  # Livox custom (ns)
}
_ABSOLUTE_FIELDS = ("timestamp", "time_stamp")


def time_field_name(fields: Mapping[str, np.ndarray]) -> str | None:
    """The per-point time field of a cloud's ``fields``, or None (``time_sec`` names the
    pair ``time_sec``/``time_nsec``)."""
    if "time_sec" in fields and "time_nsec" in fields:
        return "time_sec"
    for name in (*RELATIVE_TIME_FIELDS, *_ABSOLUTE_FIELDS):
        if name in fields:
            return name
    return None


def point_times_s(
    fields: Mapping[str, np.ndarray],
    stamp_s: float | None = None,
    field: str | None = None,
) -> np.ndarray:
    """Absolute per-point times (N,) float64 seconds from a cloud's time field.

    Args:
        fields: per-point fields by name, e.g. ``PointCloud.fields`` (each (N,)).
        stamp_s: the message (header) stamp a relative field counts from; needed for
            ``time``, ``t``, ``offset_ns``.
        field: the field to use (default: :func:`time_field_name`).
    Raises:
        DataError: no time field, a relative field without ``stamp_s``, non-finite times.
    """
    name = field or time_field_name(fields)
    if name is None:
        raise DataError(
            f"no per-point time field among {sorted(fields)} (expected one of "
            f"{[*RELATIVE_TIME_FIELDS, *_ABSOLUTE_FIELDS, 'time_sec+time_nsec']})"
        )
    if name == "time_sec" and "time_nsec" in fields:
        sec = np.asarray(fields["time_sec"], dtype=np.float64)
        nsec = np.asarray(fields["time_nsec"], dtype=np.float64)
        times = sec + nsec * 1e-9
    elif name in _ABSOLUTE_FIELDS and name in fields:
        raw = np.asarray(fields[name], dtype=np.float64)
        typical = float(np.nanmedian(np.abs(raw))) if raw.size else 0.0
        if typical > 1e14:  # nanoseconds since the epoch
            times = raw * 1e-9
        elif typical > 1e5:  # seconds since the epoch
            times = raw
        else:  # small: relative to the stamp (some drivers)
            if stamp_s is None:
                raise DataError(f"time field {name!r} holds relative times: stamp_s is needed")
            times = float(stamp_s) + raw
    elif name in RELATIVE_TIME_FIELDS and name in fields:
        if stamp_s is None:
            raise DataError(f"time field {name!r} is relative to the stamp: stamp_s is needed")
        scale = RELATIVE_TIME_FIELDS[name]
        times = float(stamp_s) + np.asarray(fields[name], dtype=np.float64) * scale
    else:
        raise DataError(
            f"time field {name!r}: not a known time field among the cloud's fields {sorted(fields)}"
        )
    if not np.isfinite(times).all():
        raise DataError(f"time field {name!r}: {int((~np.isfinite(times)).sum())} NaN/inf times")
    return times


def point_times_from_azimuth(
    points: np.ndarray,
    t_start_s: float,
    t_end_s: float,
    start_azimuth_rad: float = np.pi,
    clockwise: bool = True,
) -> np.ndarray:
    """Per-point times (N,) float64 seconds of a spinning LiDAR from each point's azimuth.

    The head turns at a constant rate from ``start_azimuth_rad`` (``atan2(y, x)`` in the
    LiDAR frame; pi = the rear, where Velodyne-style sweeps start) at ``t_start_s`` through a
    full turn at ``t_end_s``; ``clockwise`` seen from above (azimuth falling: Velodyne,
    Ouster, Hesai). Points with the start azimuth get ``t_start_s``.
    """
    pts = as_points(points, "points")
    if not (np.isfinite(t_start_s) and np.isfinite(t_end_s)) or t_end_s <= t_start_s:
        raise DataError(
            f"sweep stamps: expected t_start_s < t_end_s, got {t_start_s} and {t_end_s}"
        )
    azimuth = np.arctan2(pts[:, 1].astype(np.float64), pts[:, 0].astype(np.float64))
    turned = (start_azimuth_rad - azimuth) if clockwise else (azimuth - start_azimuth_rad)
    fraction = np.mod(turned, 2.0 * np.pi) / (2.0 * np.pi)
    return t_start_s + fraction * (t_end_s - t_start_s)


def deskew_sweep(
    points_lidar: np.ndarray,
    point_times_s: np.ndarray,
    T_world_body_at: Callable[[np.ndarray], np.ndarray],
    t_ref_s: float,
    T_body_lidar: np.ndarray | None = None,
    time_step_s: float = 1e-4,
) -> np.ndarray:
    """Move every point into the LiDAR frame at ``t_ref_s`` (e.g. the camera exposure).

    Args:
        points_lidar: (N, 3) (or (N, >=3); only xyz is moved) metres, each point in the LiDAR
            frame at its own firing time.
        point_times_s: (N,) firing times (seconds, the clock of the motion model).
        T_world_body_at: motion model: (M,) times -> (M, 4, 4) ``T_world_body`` (a
            :class:`PoseTrajectory`, a :class:`ConstantVelocity`, or any such callable).
        t_ref_s: the reference time.
        T_body_lidar: (4, 4) LiDAR pose in the body frame of the motion model (an IMU,
            the vehicle); default identity (the model tracks the LiDAR itself).
        time_step_s: firing times are grouped in bins this wide (one pose per bin;
            1e-4 s = 1.5 mm at 15 m/s); 0 = one pose per point.
    Returns:
        (N, 3) float64 points in the LiDAR frame at ``t_ref_s``, in the input order.
    """
    pts = as_points(points_lidar, "points_lidar")
    times = np.asarray(point_times_s, dtype=np.float64).reshape(-1)
    if times.shape[0] != pts.shape[0]:
        raise DataError(
            f"point_times_s: expected one time per point ({pts.shape[0]}), got {times.shape}"
        )
    if not np.isfinite(times).all() or not np.isfinite(t_ref_s):
        raise DataError("point_times_s / t_ref_s: times must be finite")
    if time_step_s < 0:
        raise DataError(f"time_step_s must be >= 0, got {time_step_s}")
    if pts.shape[0] == 0:
        return np.zeros((0, 3))
    if time_step_s > 0:
        origin = float(times.min())
        bins = np.round((times - origin) / time_step_s).astype(np.int64)
        keys, inverse = np.unique(bins, return_inverse=True)
        query = origin + keys * time_step_s
    else:
        query, inverse = times, np.arange(times.size)
    T_world_body = np.asarray(T_world_body_at(np.append(query, t_ref_s)), dtype=np.float64)
    if T_world_body.shape != (query.size + 1, 4, 4):
        raise DataError(
            f"motion model: expected ({query.size + 1}, 4, 4) poses, got {T_world_body.shape}"
        )
    T_world_lidar = T_world_body
    if T_body_lidar is not None:
        T_world_lidar = T_world_body @ check_transform(T_body_lidar, "T_body_lidar", tol=1e-5)
    T_ref_world = invert_transform(T_world_lidar[-1])
    T_ref_at = T_ref_world[None] @ T_world_lidar[:-1]  # (M, 4, 4) LiDAR(t_i) -> LiDAR(t_ref)
    R = T_ref_at[inverse, :3, :3]
    t = T_ref_at[inverse, :3, 3]
    xyz = pts[:, :3].astype(np.float64)
    return np.einsum("nij,nj->ni", R, xyz) + t
