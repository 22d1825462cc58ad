"""A capture folder as a recording: each pose held still, moving frames between poses.

For test recordings and benchmarks (and for trying the recording tools on folder data):
pose ``p`` is held for ``hold_s`` (the camera at ``camera_hz``, the LiDAR at ``lidar_hz``,
each with its own stamp jitter and transport delay), then for ``move_s`` the board moves:
the image is shifted sideways a little more each frame and, in the cloud, the board's
points (``targets``: the board points of each pose, e.g. ACFR's ``poseN_target.pcd``; else
the whole cloud) slide away. Messages are written in log-time order with rosbags' writers.

For tests of the LiDAR side of the still test, ``lidar_drift_pose`` makes one pose's board
move in the LiDAR only while its images stay still: through the hold its points turn about
the vertical axis through their centroid (up to ``lidar_drift_deg`` at the hold's end) and
move away along the ray to the centroid (up to ``lidar_drift_m``). A ``tf_static``
``{(parent, child): T_parent_child}`` is written once at the start (ROS 2 storages only).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.clouds import PointCloud, read_cloud
from lidarcam.errors import ConfigError

from .writers import RecordingWriter


@dataclass(frozen=True)
class HoldSettings:
    """Timeline of a synthetic calibration recording (seconds, Hz, pixels, metres)."""

    hold_s: float = 1.0
    move_s: float = 0.5
    camera_hz: float = 15.0
    lidar_hz: float = 10.0
    jitter_s: float = 0.002
    transport_s: float = 0.01
    image_shift_px_per_s: float = 80.0
    board_shift_m_per_s: float = 0.6
    image_scale: float = 1.0
    encoding: str = "bgr8"
    start_ns: int = 1_600_000_000_000_000_000
    seed: int = 0
    lidar_drift_pose: int = -1
    lidar_drift_deg: float = 0.0
    lidar_drift_m: float = 0.0

    def __post_init__(self):
        if min(self.hold_s, self.camera_hz, self.lidar_hz, self.image_scale) <= 0:
            raise ConfigError("HoldSettings: hold_s, camera_hz, lidar_hz, image_scale must be > 0")


def scaled_camera(camera: CameraModel, scale: float) -> CameraModel:
    """The camera of images resized by ``scale`` (pixel centres kept)."""
    K = camera.K.copy()
    K[0, 0] *= scale
    K[1, 1] *= scale
    K[0, 2] = (K[0, 2] + 0.5) * scale - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * scale - 0.5
    w, h = round(camera.width * scale), round(camera.height * scale)
    return CameraModel(K, camera.D, camera.model, w, h)


def _board_mask(cloud: PointCloud, target: PointCloud | None) -> np.ndarray:
    if target is None or len(target) == 0:
        return np.ones(len(cloud), bool)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(target.xyz).query(cloud.xyz, distance_upper_bound=1e-3)
    return np.isfinite(d)


def _drifted(xyz: np.ndarray, mask: np.ndarray, fraction: float, s: HoldSettings) -> np.ndarray:
    """The board points (``mask``) turned and pushed back by ``fraction`` of the drift."""
    from lidarcam.geometry import rotation_from_rpy

    out = xyz.copy()
    pts = out[mask]
    c = pts.mean(axis=0)
    R = rotation_from_rpy(0.0, 0.0, np.radians(s.lidar_drift_deg * fraction))
    ray = c / max(float(np.linalg.norm(c)), 1e-9)
    out[mask] = (pts - c) @ R.T + c + ray * (s.lidar_drift_m * fraction)
    return out


def write_hold_recording(
    out: str | os.PathLike,
    images: list[Path],
    clouds: list[Path],
    camera: CameraModel,
    targets: list[Path | None] | None = None,
    settings: HoldSettings = HoldSettings(),
    storage: str = "",
    topics: tuple[str, str, str] = ("/camera/image", "/velodyne_points", "/camera/camera_info"),
    tf_static: dict[tuple[str, str], np.ndarray] | None = None,
) -> dict:
    """Write the recording; returns {"poses": [(hold start s, hold end s)], ...} truth."""
    import cv2

    from lidarcam.io import read_image

    if len(images) != len(clouds) or not images:
        raise ConfigError(f"{len(images)} images and {len(clouds)} clouds: need equal, > 0")
    rng = np.random.default_rng(settings.seed)
    cam = scaled_camera(camera, settings.image_scale) if settings.image_scale != 1 else camera
    period = settings.hold_s + settings.move_s
    total = period * len(images)
    events = []  # (log_ns, kind, stamp_ns, pose, phase seconds into the move or -1)
    for kind, hz, offset in (
        ("image", settings.camera_hz, 0.0),
        ("cloud", settings.lidar_hz, 0.013),
    ):
        n = int(total * hz)
        t = offset + np.arange(n) / hz + rng.normal(0, settings.jitter_s, n)
        t = np.sort(t[(t >= 0) & (t < total)])
        for ti in t:
            pose, into = int(ti // period), ti % period
            moving = into - settings.hold_s if into >= settings.hold_s else -1.0
            stamp = settings.start_ns + int(round(ti * 1e9))
            log = stamp + int(settings.transport_s * 1e9 * (1 + rng.random()))
            events.append((log, kind, stamp, pose, moving))
    events.sort()
    cache: dict = {}

    def load(pose: int):
        if pose not in cache:
            cache.clear()
            img = read_image(images[pose])
            if settings.image_scale != 1:
                img = cv2.resize(img, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
            cloud = read_cloud(clouds[pose])
            tgt = read_cloud(targets[pose]) if targets and targets[pose] else None
            cache[pose] = (img, cloud, _board_mask(cloud, tgt))
        return cache[pose]

    truth = {
        "poses": [(p * period, p * period + settings.hold_s) for p in range(len(images))],
        "start_ns": settings.start_ns,
    }
    cam_topic, cloud_topic, info_topic = topics
    with RecordingWriter(out, storage=storage) as w:
        if tf_static:
            w.tf_static(settings.start_ns, tf_static)
        for log, kind, stamp, pose, moving in events:
            img, cloud, mask = load(pose)
            if kind == "image":
                if moving >= 0:
                    dx = settings.image_shift_px_per_s * settings.image_scale * (moving + 0.1)
                    M = np.float32([[1, 0, dx], [0, 1, 0]])
                    img = cv2.warpAffine(
                        img, M, (img.shape[1], img.shape[0]), borderMode=cv2.BORDER_REPLICATE
                    )
                w.camera_info(info_topic, stamp, cam, log_ns=log)
                w.image(cam_topic, stamp, img, encoding=settings.encoding, log_ns=log)
            else:
                if moving >= 0:
                    xyz = cloud.xyz.copy()
                    xyz[mask, 1] += settings.board_shift_m_per_s * (moving + 0.1)
                    cloud = PointCloud(xyz, cloud.fields, cloud.source)
                elif pose == settings.lidar_drift_pose:
                    into = (stamp - settings.start_ns) * 1e-9 - pose * period
                    xyz = _drifted(cloud.xyz, mask, min(1.0, into / settings.hold_s), settings)
                    cloud = PointCloud(xyz, cloud.fields, cloud.source)
                w.cloud(cloud_topic, stamp, cloud, log_ns=log)
    return truth
