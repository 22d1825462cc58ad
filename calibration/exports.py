"""The extrinsic as files: ``extrinsics.yaml`` (T, translation + quaternion + rpy, its 6x6
covariance, the inputs and settings used, the tool version) and, on request, KITTI's
``calib_velo_to_cam.txt`` (raw) and ``Tr_velo_to_cam:`` line (object benchmark) and ROS
``static_transform_publisher`` lines (frame names settable)."""

from __future__ import annotations

import os
import re
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from lidarcam import __version__
from lidarcam.errors import ConfigError
from lidarcam.geometry import invert_transform, quat_xyzw_from_rotation, rpy_from_rotation
from lidarcam.io import write_text_atomic, write_yaml

from .uncertainty import STATISTICAL

KITTI_OBJECT_FILE = "calib_Tr_velo_to_cam.txt"
ROS_FILE = "static_transform_publisher.txt"
_FRAME_ID = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_./-]*$")


def extrinsics_document(
    T_cam_lidar: np.ndarray,
    covariance: np.ndarray,
    inputs: dict,
    settings: dict | None = None,
    ring_corrections: dict | None = None,
    covariance_method: str | None = None,
) -> dict:
    """The ``extrinsics.yaml`` mapping (DESIGN.md): T, xyz + quaternion + rpy, covariance,
    and the LiDAR's per-ring range corrections when they were estimated
    (:func:`.report.ring_corrections_document`)."""
    R, t = T_cam_lidar[:3, :3], T_cam_lidar[:3, 3]
    std = np.sqrt(np.clip(np.diag(covariance), 0, None))
    doc = {
        "T_cam_lidar": T_cam_lidar.tolist(),
        "xyz_m": t.tolist(),
        "quat_xyzw": quat_xyzw_from_rotation(R).tolist(),
        "rpy_rad": rpy_from_rotation(R).tolist(),
        "convention": "p_cam = T_cam_lidar @ p_lidar; rpy: R = Rz(yaw) Ry(pitch) Rx(roll)",
        "covariance": np.asarray(covariance).tolist(),
        "covariance_order": ["rx_rad", "ry_rad", "rz_rad", "tx_m", "ty_m", "tz_m"],
        "covariance_note": "rotation as a left perturbation about the camera axes",
        "covariance_method": covariance_method or STATISTICAL,
        "std": {"rotation_deg": np.degrees(std[:3]).tolist(), "translation_m": std[3:].tolist()},
        "inputs": inputs,
        "settings": settings or {},
        "tool": f"lidarcam {__version__}",
    }
    if ring_corrections:
        doc["lidar_ring_corrections"] = ring_corrections
    return doc


def kitti_calib_time(when: datetime | None = None) -> str:
    """A ``calib_time`` value as KITTI writes it (``15-Mar-2012 11:37:16``), UTC."""
    when = when or datetime.now(timezone.utc)
    months = "Jan Feb Mar Apr May Jun Jul Aug Sep Oct Nov Dec".split()
    return f"{when.day:02d}-{months[when.month - 1]}-{when.year} {when:%H:%M:%S}"


def _fmt(values) -> str:
    return " ".join(f"{v:.6e}" for v in values)


def kitti_velo_to_cam_text(T_cam_lidar: np.ndarray, calib_time: str | None = None) -> str:
    """KITTI raw ``calib_velo_to_cam.txt`` content (R row-major, T in metres);
    ``calib_time`` defaults to now (UTC) in KITTI's form, ``15-Mar-2012 11:37:16``."""
    R, t = T_cam_lidar[:3, :3], T_cam_lidar[:3, 3]
    calib_time = kitti_calib_time() if calib_time is None else calib_time
    return (
        f"calib_time: {calib_time}\nR: {_fmt(R.ravel())}\nT: {_fmt(t)}\n"
        f"delta_f: {_fmt([0, 0])}\ndelta_c: {_fmt([0, 0])}\n"
    )


def kitti_object_text(T_cam_lidar: np.ndarray) -> str:
    """The KITTI object-benchmark ``Tr_velo_to_cam:`` line (3x4 row-major, metres), as in
    ``calib/*.txt`` of the object benchmark (read back by :func:`lidarcam.io.read_extrinsics`)."""
    return f"Tr_velo_to_cam: {_fmt(np.asarray(T_cam_lidar)[:3].ravel())}\n"


def check_frame_id(name: str, setting: str) -> str:
    """A ROS frame id: non-empty, no spaces or control characters, no leading ``/`` (tf2
    refuses it)."""
    if not isinstance(name, str) or not _FRAME_ID.match(name):
        raise ConfigError(
            f"{setting} must be a ROS frame id (letters, digits, _ . - /, not starting with "
            f"'/'), got {name!r}"
        )
    return name


def ros_static_transform_lines(
    T_cam_lidar: np.ndarray, lidar_frame: str = "lidar", camera_frame: str = "camera"
) -> str:
    """ROS 1 and ROS 2 ``static_transform_publisher`` commands publishing the camera frame
    in the LiDAR frame (parent = LiDAR, child = camera: the pose ``T_lidar_cam``).

    The camera frame of ``T_cam_lidar`` is the OpenCV *optical* frame (x right, y down,
    z forward), ROS's ``<camera>_optical_frame`` convention (REP 103): name the child frame
    accordingly (``camera_color_optical_frame``), not the x-forward camera body frame.
    """
    lidar_frame = check_frame_id(lidar_frame, "parent_frame")
    camera_frame = check_frame_id(camera_frame, "child_frame")
    T_lidar_cam = invert_transform(T_cam_lidar)
    x, y, z = T_lidar_cam[:3, 3]
    qx, qy, qz, qw = quat_xyzw_from_rotation(T_lidar_cam[:3, :3])
    nums = f"{x:.6f} {y:.6f} {z:.6f} {qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}"
    ros1 = f"rosrun tf2_ros static_transform_publisher {nums} {lidar_frame} {camera_frame}"
    ros2 = (
        f"ros2 run tf2_ros static_transform_publisher --x {x:.6f} --y {y:.6f} --z {z:.6f} "
        f"--qx {qx:.9f} --qy {qy:.9f} --qz {qz:.9f} --qw {qw:.9f} "
        f"--frame-id {lidar_frame} --child-frame-id {camera_frame}"
    )
    return f"# ROS 1\n{ros1}\n# ROS 2\n{ros2}\n"


def write_extrinsics(
    out: str | os.PathLike,
    T_cam_lidar: np.ndarray,
    covariance: np.ndarray,
    inputs: dict,
    settings: dict | None = None,
    export_kitti: bool = False,
    export_ros: bool = False,
    ring_corrections: dict | None = None,
    covariance_method: str | None = None,
    parent_frame: str = "lidar",
    child_frame: str = "camera",
) -> list[Path]:
    """Write ``extrinsics.yaml`` and, on request, the KITTI files ``calib_velo_to_cam.txt``
    (raw: ``R:``/``T:``) and ``calib_Tr_velo_to_cam.txt`` (object benchmark:
    ``Tr_velo_to_cam:``), and ``static_transform_publisher.txt`` (ROS, ``parent_frame`` =
    the LiDAR's, ``child_frame`` = the camera's optical frame). Returns the paths written."""
    out = Path(out)
    if export_ros:  # before writing anything
        check_frame_id(parent_frame, "parent_frame")
        check_frame_id(child_frame, "child_frame")
    doc = extrinsics_document(
        T_cam_lidar, covariance, inputs, settings, ring_corrections, covariance_method
    )
    paths = [write_yaml(out / "extrinsics.yaml", doc)]
    if export_kitti:
        paths.append(
            write_text_atomic(out / "calib_velo_to_cam.txt", kitti_velo_to_cam_text(T_cam_lidar))
        )
        paths.append(write_text_atomic(out / KITTI_OBJECT_FILE, kitti_object_text(T_cam_lidar)))
    if export_ros:
        ros = ros_static_transform_lines(T_cam_lidar, parent_frame, child_frame)
        paths.append(write_text_atomic(out / ROS_FILE, ros))
    return paths
