"""Ego motion from a recording's odometry or IMU topic, for de-skewing the sweeps of
``extract --mode frames`` (hooks of :func:`~lidarcam.datasets.recordings.extract.extract_frames`).

- an **odometry topic** (``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``): its poses,
  read in one pass before the frames (they are small), make a
  :class:`~lidarcam.datasets.recordings.motion.PoseTrajectory` ``T_world_body`` (SLERP +
  linear between the stamps) and :class:`TrajectoryDeskew` moves every point with it. The
  body is the odometry's ``child_frame_id``; ``T_body_lidar`` comes from ``/tf_static`` when
  it links the body and the cloud's frame, else identity (a note says so);
- an **IMU topic** (``sensor_msgs/Imu``): :class:`ImuDeskew` integrates the gyro for the
  rotation (rotated into the LiDAR frame with ``/tf_static``'s ``T_lidar_imu``, else
  identity) and takes the linear velocity from LiDAR odometry against the previous sweep
  (:class:`~lidarcam.datasets.recordings.frame_deskew.OdometryDeskew`); without a previous
  sweep or when the registration fails the sweep is de-skewed for the rotation only (a note
  says so).

Times are kept as seconds from the first message of the motion topic (float64 epoch
seconds would lose ~0.2 us).
"""

from __future__ import annotations

import logging
import os

import numpy as np

from lidarcam.clouds import PointCloud
from lidarcam.errors import DataError

from .frame_deskew import OdometryDeskew

log = logging.getLogger(__name__)

ODOMETRY_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped")
IMU_TYPES = ("sensor_msgs/msg/Imu",)


def _sorted_unique(stamps_ns: list[int], *rows):
    """Rows sorted by stamp; of repeated stamps the first is kept."""
    st = np.asarray(stamps_ns, dtype=np.int64)
    order = np.argsort(st, kind="stable")
    order = order[np.concatenate([[True], np.diff(st[order]) > 0])]
    return (st[order], *(np.asarray(r)[order] for r in rows))


def read_static_transforms(rec) -> dict:
    """``{(parent, child): T}`` of the recording's ``/tf_static`` ({} without it)."""
    from .messages import static_transforms

    if "/tf_static" not in rec.topics():
        return {}
    return static_transforms(i.message() for i in rec.messages(["/tf_static"]))


def read_odometry(rec, topic: str, progress: bool = False):
    """(stamps_ns (K,), T_world_body (K, 4, 4), world frame, body frame) of an odometry topic.

    Raises:
        DataError: a missing topic, another type, fewer than 2 poses.
    """
    from .messages import odometry_sample, transform_from_pose
    from .pointcloud2 import stamp_ns_of
    from .source import check_type

    rec.require([topic])
    msgtype = check_type(rec, topic, ODOMETRY_TYPES, "odometry")
    stamps, poses, world, body = [], [], "", ""
    for item in rec.messages([topic], progress, "odometry"):
        msg = item.message()
        try:
            if msgtype == "nav_msgs/msg/Odometry":
                s = odometry_sample(msg)
                stamp, T, world, body = s.stamp_ns, s.T_parent_child, s.frame_id, s.child_frame_id
            else:
                stamp = stamp_ns_of(msg.header)
                T = transform_from_pose(msg.pose.position, msg.pose.orientation)
                world = str(msg.header.frame_id)
        except DataError as exc:
            log.warning("%s:%s[%d]: %s", rec.path, topic, item.index, exc)
            continue
        stamps.append(stamp)
        poses.append(T)
    if len(stamps) < 2:
        raise DataError(f"{rec.path}: {topic} has {len(stamps)} usable poses, need >= 2")
    st, T = _sorted_unique(stamps, np.stack(poses))
    return st, T, world, body


def read_gyro(rec, topic: str, progress: bool = False):
    """(stamps_ns (K,), angular velocity (K, 3) rad/s in the IMU frame, IMU frame)."""
    from .messages import imu_sample
    from .source import check_type

    rec.require([topic])
    check_type(rec, topic, IMU_TYPES, "an IMU")
    stamps, omega, frame = [], [], ""
    for item in rec.messages([topic], progress, "imu"):
        s = imu_sample(item.message())
        if not np.isfinite(s.angular_velocity_rad_s).all():
            continue
        stamps.append(s.stamp_ns)
        omega.append(s.angular_velocity_rad_s)
        frame = s.frame_id
    if len(stamps) < 2:
        raise DataError(f"{rec.path}: {topic} has {len(stamps)} usable IMU samples, need >= 2")
    st, w = _sorted_unique(stamps, np.stack(omega))
    return st, w, frame


def integrate_gyro(times_s: np.ndarray, omega_rad_s: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotations ``R_world_body`` (the first = identity) from body-frame angular
    velocities (K, 3) at (K,) increasing times: ``R_k+1 = R_k exp(dt (w_k + w_k+1) / 2)``."""
    from scipy.spatial.transform import Rotation

    t = np.asarray(times_s, np.float64)
    w = np.asarray(omega_rad_s, np.float64).reshape(-1, 3)
    if t.shape != (w.shape[0],) or t.size < 2 or not (np.diff(t) > 0).all():
        raise DataError("integrate_gyro: expected (K,) increasing times and (K, 3) rates, K >= 2")
    steps = Rotation.from_rotvec(0.5 * (w[1:] + w[:-1]) * np.diff(t)[:, None])
    R = [np.eye(3)]
    for step in steps.as_matrix():
        R.append(R[-1] @ step)
    return np.stack(R)


class TrajectoryDeskew:
    """Hook ``(sweep, t_ref_ns) -> PointCloud``: de-skew with the poses of an odometry topic.

    Args:
        stamps_ns, T_world_body: the poses (:func:`read_odometry`).
        body_frame: their child frame (``""``: unknown, taken as the LiDAR's).
        transforms: ``/tf_static`` (:func:`read_static_transforms`) for ``T_body_lidar``.
        max_extrapolation_s: how far past the first / last pose a point may be.
    """

    def __init__(
        self,
        stamps_ns,
        T_world_body,
        body_frame="",
        transforms=None,
        max_extrapolation_s: float = 0.05,
        source: str = "odometry",
    ):
        from .motion import PoseTrajectory

        self.origin_ns = int(stamps_ns[0])
        times = (np.asarray(stamps_ns, np.int64) - self.origin_ns) * 1e-9
        self.trajectory = PoseTrajectory(times, T_world_body, max_extrapolation_s)
        self.body_frame, self.transforms = body_frame, dict(transforms or {})
        self.T_body_lidar: np.ndarray | None = None
        self.notes: list[str] = []
        self.source = source

    def describe(self) -> str:
        return f"poses of {self.source} ({len(self.trajectory.times_s)} poses)"

    def body_to_lidar(self, lidar_frame: str) -> np.ndarray:
        """``T_body_lidar`` from ``/tf_static`` (cached), else identity with a note."""
        from .messages import transform_between

        if self.T_body_lidar is None:
            body, lidar = self.body_frame.lstrip("/"), lidar_frame.lstrip("/")
            T = np.eye(4)
            if body and lidar and body != lidar:
                try:
                    T = transform_between(self.transforms, body, lidar)
                    log.info("T_%s_%s from /tf_static", body, lidar)
                except DataError as exc:
                    self.notes.append(f"{self.source}: LiDAR taken at the body origin: {exc}")
                    log.info("%s", self.notes[-1])
            self.T_body_lidar = T
        return self.T_body_lidar

    def __call__(self, sweep, t_ref_ns: int) -> PointCloud:
        from .deskew import deskew_sweep

        cloud = sweep.cloud
        times = cloud.fields.get("time_s")
        if times is None:
            self.notes.append(f"{cloud.source}: no per-point times: not de-skewed")
            return cloud
        T_body_lidar = self.body_to_lidar(sweep.frame_id)
        base = (sweep.stamp_ns - self.origin_ns) * 1e-9
        t_ref = (int(t_ref_ns) - self.origin_ns) * 1e-9
        try:
            xyz = deskew_sweep(
                cloud.xyz,
                base + np.asarray(times, np.float64),
                self.trajectory,
                t_ref,
                T_body_lidar,
            )
        except DataError as exc:
            self.notes.append(f"{cloud.source}: not de-skewed: {exc}")
            return cloud
        return PointCloud(xyz, cloud.fields, cloud.source)


class ImuDeskew(OdometryDeskew):
    """Hook ``(sweep, t_ref_ns) -> PointCloud``: the rotation from the integrated gyro, the
    linear velocity (LiDAR frame, constant over the sweep) from LiDAR odometry; rotation
    only when LiDAR odometry has no estimate for the sweep."""

    def __init__(
        self,
        stamps_ns,
        omega_rad_s,
        imu_frame="",
        transforms=None,
        max_gap_s: float = 0.25,
        step_s: float = 1e-3,
        source: str = "imu",
    ):
        super().__init__(max_gap_s)
        self.origin_ns = int(stamps_ns[0])
        self.times_s = (np.asarray(stamps_ns, np.int64) - self.origin_ns) * 1e-9
        self.omega = np.asarray(omega_rad_s, np.float64)
        self.R_world_imu = integrate_gyro(self.times_s, self.omega)
        self.imu_frame, self.transforms = imu_frame, dict(transforms or {})
        self.R_imu_lidar: np.ndarray | None = None
        self.step_s, self.source = float(step_s), source

    def describe(self) -> str:
        return f"gyro of {self.source} ({len(self.times_s)} samples) + LiDAR odometry velocity"

    def imu_to_lidar(self, lidar_frame: str) -> np.ndarray:
        from .messages import transform_between

        if self.R_imu_lidar is None:
            imu, lidar = self.imu_frame.lstrip("/"), lidar_frame.lstrip("/")
            R = np.eye(3)
            if imu and lidar and imu != lidar:
                try:
                    R = transform_between(self.transforms, imu, lidar)[:3, :3]
                except DataError as exc:
                    self.notes.append(f"{self.source}: IMU axes taken as the LiDAR's: {exc}")
                    log.info("%s", self.notes[-1])
            self.R_imu_lidar = R
        return self.R_imu_lidar

    def rotation_at(self, times_s: np.ndarray, lidar_frame: str) -> np.ndarray:
        """(M, 3, 3) ``R_world_lidar`` at times (s from the first IMU sample), SLERP."""
        from scipy.spatial.transform import Rotation, Slerp

        t = self.times_s
        if times_s.min() < t[0] - 0.05 or times_s.max() > t[-1] + 0.05:
            raise DataError(
                f"{self.source}: the sweep ({times_s.min():.3f} .. {times_s.max():.3f} s) is "
                f"outside the IMU samples ({t[0]:.3f} .. {t[-1]:.3f} s)"
            )
        R = Slerp(t, Rotation.from_matrix(self.R_world_imu))(np.clip(times_s, t[0], t[-1]))
        R_il = self.imu_to_lidar(lidar_frame)
        return R.as_matrix() @ R_il[None]

    def __call__(self, sweep, t_ref_ns: int) -> PointCloud:
        from .deskew import deskew_sweep
        from .motion import PoseTrajectory

        times, motion = self.estimate(sweep)
        cloud = sweep.cloud
        if times is None:
            return cloud
        if motion is None:
            # estimate() noted why LiDAR odometry has no velocity: the rotation still applies
            note = self.notes.pop().replace(": not de-skewed:", ":")
            self.notes.append(f"{note}; rotation-only de-skew (gyro)")
            v = np.zeros(3)
        else:
            v = np.asarray(motion.linear_mps, np.float64)
        base = (sweep.stamp_ns - self.origin_ns) * 1e-9
        t_ref = (int(t_ref_ns) - self.origin_ns) * 1e-9
        t_pts = base + times
        lo, hi = min(t_pts.min(), t_ref), max(t_pts.max(), t_ref)
        if hi - lo < 1e-9:  # every point fired at the reference time: nothing to move
            return cloud
        grid = np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / self.step_s)) + 1))
        try:
            R = self.rotation_at(grid, sweep.frame_id)
        except DataError as exc:
            self.notes.append(f"{cloud.source}: not de-skewed: {exc}")
            return cloud
        # p(t) = integral of R_world_lidar(s) v ds (trapezoid on the grid)
        vel = R @ v
        p = np.concatenate(
            [[np.zeros(3)], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(grid)[:, None], 0)]
        )
        T = np.tile(np.eye(4), (grid.size, 1, 1))
        T[:, :3, :3], T[:, :3, 3] = R, p
        xyz = deskew_sweep(cloud.xyz, t_pts, PoseTrajectory(grid, T), t_ref)
        return PointCloud(xyz, cloud.fields, cloud.source)


def write_odometry(
    writer, topic: str, stamp_ns: int, T_world_body, frame_id="odom", child_frame_id="base_link"
) -> None:
    """Write one ``nav_msgs/Odometry`` (pose ``T_world_body``, zero twist) with a
    :class:`~lidarcam.datasets.recordings.writers.RecordingWriter` (test recordings, tools)."""
    from scipy.spatial.transform import Rotation

    T = np.asarray(T_world_body, np.float64)
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    g = "geometry_msgs/msg/"
    V, P, Q = writer.types(g + "Vector3"), writer.types(g + "Point"), writer.types(g + "Quaternion")
    pose = writer.types(g + "Pose")(
        position=P(x=T[0, 3], y=T[1, 3], z=T[2, 3]), orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3])
    )
    zero = V(x=0.0, y=0.0, z=0.0)
    twist = writer.types(g + "Twist")(linear=zero, angular=zero)
    msg = writer.types("nav_msgs/msg/Odometry")(
        header=writer.header(int(stamp_ns), frame_id),
        child_frame_id=child_frame_id,
        pose=writer.types(g + "PoseWithCovariance")(pose=pose, covariance=np.zeros(36)),
        twist=writer.types(g + "TwistWithCovariance")(twist=twist, covariance=np.zeros(36)),
    )
    writer.write(topic, msg, int(stamp_ns))


def ego_motion_deskew(
    path: str | os.PathLike, odom_topic: str = "", imu_topic: str = "", progress: bool = False
):
    """The de-skew hook for a recording: its odometry topic's poses when given, else its
    IMU's gyro (+ LiDAR odometry's velocity), else LiDAR odometry alone
    (:class:`~lidarcam.datasets.recordings.frame_deskew.OdometryDeskew`).

    Raises:
        DataError: a missing topic (those there are listed), another type, < 2 samples.
    """
    from .source import open_recording

    if not odom_topic and not imu_topic:
        return OdometryDeskew()
    with open_recording(path) as rec:
        tfs = read_static_transforms(rec)
        if odom_topic:
            if imu_topic:
                log.info("odometry topic %s given: the IMU %s is not used", odom_topic, imu_topic)
            st, T, _world, body = read_odometry(rec, odom_topic, progress)
            return TrajectoryDeskew(st, T, body, tfs, source=f"{rec.path}:{odom_topic}")
        st, w, frame = read_gyro(rec, imu_topic, progress)
        return ImuDeskew(st, w, frame, tfs, source=f"{rec.path}:{imu_topic}")
