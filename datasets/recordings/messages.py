"""The other messages of a recording: ``CameraInfo`` (-> :class:`~lidarcam.camera.CameraModel`,
``camera.yaml``), ``Imu``, ``Odometry`` and ``/tf_static`` (a starting extrinsic).

Each reader takes a deserialised rosbags message (ROS 1 or ROS 2 field names) and returns
plain arrays; names carry frames and units.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.errors import DataError

from .pointcloud2 import stamp_ns_of


def _field(msg, *names):
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise DataError(f"{type(msg).__name__}: none of the fields {names}")


def camera_from_info(msg, source: str = "CameraInfo") -> CameraModel:
    """The camera model of a ``sensor_msgs/CameraInfo`` (``K``/``k``, ``D``/``d``).

    Raises:
        DataError: an all-zero K (an uncalibrated camera), an unknown distortion model.
    """
    K = np.asarray(_field(msg, "k", "K"), dtype=np.float64).reshape(-1)
    if K.size != 9 or not np.any(K):
        raise DataError(f"{source}: camera_info has no camera matrix (K is all zeros)")
    D = np.asarray(_field(msg, "d", "D"), dtype=np.float64).reshape(-1)
    return CameraModel.from_dict(
        {
            "width": int(msg.width),
            "height": int(msg.height),
            "distortion_model": str(msg.distortion_model or "plumb_bob"),
            "K": K.tolist(),
            "D": D.tolist(),
        },
        source,
    )


class CameraInfoMismatch(DataError):
    """The images are not the size the CameraInfo says: the whole recording is unusable
    with that camera model (not one bad item)."""


def check_image_size(camera: CameraModel, image: np.ndarray, source: str) -> None:
    """CameraInfoMismatch (a DataError) when an image's size disagrees with the camera_info's."""
    h, w = image.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise CameraInfoMismatch(
            f"{source}: image is {w}x{h} but the camera_info says {camera.width}x{camera.height}"
        )


@dataclass(frozen=True)
class ImuSample:
    """One ``sensor_msgs/Imu``: ``stamp_ns``, ``angular_velocity_rad_s`` (3,),
    ``linear_acceleration_m_s2`` (3,), ``quat_xyzw`` (4,) (zeros when not provided),
    all in the IMU frame ``frame_id``."""

    stamp_ns: int
    frame_id: str
    angular_velocity_rad_s: np.ndarray
    linear_acceleration_m_s2: np.ndarray
    quat_xyzw: np.ndarray


def imu_sample(msg) -> ImuSample:
    w, a, q = msg.angular_velocity, msg.linear_acceleration, msg.orientation
    return ImuSample(
        stamp_ns_of(msg.header),
        str(msg.header.frame_id),
        np.array([w.x, w.y, w.z], dtype=np.float64),
        np.array([a.x, a.y, a.z], dtype=np.float64),
        np.array([q.x, q.y, q.z, q.w], dtype=np.float64),
    )


@dataclass(frozen=True)
class OdometrySample:
    """One ``nav_msgs/Odometry``: ``T_parent_child`` (4, 4) (``frame_id`` <- ``child_frame_id``),
    twist in the child frame (``linear_m_s``, ``angular_rad_s``)."""

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    T_parent_child: np.ndarray
    linear_m_s: np.ndarray
    angular_rad_s: np.ndarray


def transform_from_pose(position, orientation) -> np.ndarray:
    """4x4 from a ROS position/translation (x y z) and quaternion (x y z w)."""
    from scipy.spatial.transform import Rotation

    q = np.array([orientation.x, orientation.y, orientation.z, orientation.w], dtype=np.float64)
    if not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
        raise DataError(f"quaternion {q.tolist()} is not a rotation")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
    T[:3, 3] = [position.x, position.y, position.z]
    return T


def odometry_sample(msg) -> OdometrySample:
    pose, twist = msg.pose.pose, msg.twist.twist
    return OdometrySample(
        stamp_ns_of(msg.header),
        str(msg.header.frame_id),
        str(msg.child_frame_id),
        transform_from_pose(pose.position, pose.orientation),
        np.array([twist.linear.x, twist.linear.y, twist.linear.z], dtype=np.float64),
        np.array([twist.angular.x, twist.angular.y, twist.angular.z], dtype=np.float64),
    )


def static_transforms(msgs) -> dict[tuple[str, str], np.ndarray]:
    """``{(parent, child): T_parent_child}`` from ``tf2_msgs/TFMessage`` messages."""
    out: dict[tuple[str, str], np.ndarray] = {}
    for msg in msgs:
        for tf in msg.transforms:
            key = (str(tf.header.frame_id).lstrip("/"), str(tf.child_frame_id).lstrip("/"))
            out[key] = transform_from_pose(tf.transform.translation, tf.transform.rotation)
    return out


def transform_between(
    transforms: dict[tuple[str, str], np.ndarray], target: str, source: str
) -> np.ndarray:
    """``T_target_source`` (4, 4) chained through a TF tree (edges both ways).

    Raises:
        DataError: the frames are not connected, listing the frames there are.
    """
    target, source = target.lstrip("/"), source.lstrip("/")
    edges: dict[str, list[tuple[str, np.ndarray]]] = {}
    for (parent, child), T in transforms.items():
        edges.setdefault(parent, []).append((child, T))  # T_parent_child: child -> parent
        edges.setdefault(child, []).append((parent, np.linalg.inv(T)))
    # breadth-first from the target: T_target_frame for each frame reached
    reached = {target: np.eye(4)}
    queue = deque([target])
    while queue:
        frame = queue.popleft()
        for other, T_frame_other in edges.get(frame, []):
            if other not in reached:
                reached[other] = reached[frame] @ T_frame_other
                queue.append(other)
    if source not in reached:
        frames = sorted(edges)
        raise DataError(
            f"/tf_static: no transform between {target!r} and {source!r} (frames: "
            f"{', '.join(frames) or 'none'})"
        )
    return reached[source]
