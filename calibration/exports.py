"""The extrinsic as files: ``extrinsics.yaml`` (T, translation + quaternion + rpy, its 6x6
covariance, the inputs and settings used, the tool version) and, on request, KITTI's
``calib_velo_to_cam.txt`` and ROS ``static_transform_publisher`` lines."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lidarcam import __version__
from lidarcam.geometry import invert_transform, quat_xyzw_from_rotation, rpy_from_rotation
from lidarcam.io import write_text_atomic, write_yaml

from .uncertainty import STATISTICAL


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


def kitti_velo_to_cam_text(T_cam_lidar: np.ndarray, calib_time: str = "lidarcam") -> str:
    """KITTI ``calib_velo_to_cam.txt`` content (R row-major, T in metres)."""
    R, t = T_cam_lidar[:3, :3], T_cam_lidar[:3, 3]

    def fmt(values):
        return " ".join(f"{v:.6e}" for v in values)

    return (
        f"calib_time: {calib_time}\nR: {fmt(R.ravel())}\nT: {fmt(t)}\n"
        f"delta_f: {fmt([0, 0])}\ndelta_c: {fmt([0, 0])}\n"
    )


def ros_static_transform_lines(
    T_cam_lidar: np.ndarray, lidar_frame: str = "lidar", camera_frame: str = "camera"
) -> str:
    """ROS 1 and ROS 2 ``static_transform_publisher`` commands publishing the camera frame
    in the LiDAR frame (parent = LiDAR, child = camera: the pose ``T_lidar_cam``)."""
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
) -> list[Path]:
    """Write ``extrinsics.yaml`` and, on request, ``calib_velo_to_cam.txt`` and
    ``static_transform_publisher.txt``. Returns the paths written."""
    out = Path(out)
    doc = extrinsics_document(
        T_cam_lidar, covariance, inputs, settings, ring_corrections, covariance_method
    )
    paths = [write_yaml(out / "extrinsics.yaml", doc)]
    if export_kitti:
        paths.append(
            write_text_atomic(out / "calib_velo_to_cam.txt", kitti_velo_to_cam_text(T_cam_lidar))
        )
    if export_ros:
        paths.append(
            write_text_atomic(
                out / "static_transform_publisher.txt", ros_static_transform_lines(T_cam_lidar)
            )
        )
    return paths
