"""Write recordings with rosbags' writers: ROS 1 ``.bag``, ROS 2 bags (``mcap`` or ``sqlite3``).

For test recordings, benchmarks and converting capture folders to bags; the messages are
built from rosbags' type store and serialised by it (no hand-made bytes)::

    with RecordingWriter("run.bag") as w:           # or "run_mcap/" with storage="mcap"
        w.camera_info("/cam/camera_info", stamp_ns, camera)
        w.image("/cam/image_raw", stamp_ns, bgr)    # sensor_msgs/Image, bgr8
        w.cloud("/velodyne_points", stamp_ns, cloud)  # PointCloud2, every field of the cloud
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.clouds import PointCloud
from lidarcam.errors import ConfigError, DataError

from .images import image_payload
from .pointcloud2 import pointcloud2_payload

STORAGES = ("ros1", "mcap", "sqlite3")


class RecordingWriter:
    """A bag being written (context manager; topics are added on first use).

    Args:
        path: ``.bag`` file (ROS 1) or ROS 2 bag folder (must not exist).
        storage: ``ros1``, ``mcap`` or ``sqlite3``; default from the path (``.bag`` = ros1,
            else mcap).
        compression: ROS 1 chunk compression ``none``, ``lz4`` or ``bz2``.
    """

    def __init__(self, path: str | os.PathLike, storage: str = "", compression: str = "none"):
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        storage = storage or ("ros1" if self.path.suffix == ".bag" else "mcap")
        if storage not in STORAGES:
            raise ConfigError(f"storage must be one of {STORAGES}, got {storage!r}")
        if self.path.exists():
            raise DataError(f"{self.path}: exists already, not overwriting")
        self.storage = storage
        self.is_ros2 = storage != "ros1"
        self.store = get_typestore(Stores.ROS2_HUMBLE if self.is_ros2 else Stores.ROS1_NOETIC)
        if storage == "ros1":
            from rosbags.rosbag1 import Writer

            self._writer = Writer(self.path)
            if compression != "none":
                self._writer.set_compression(Writer.CompressionFormat[compression.upper()])
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        self._conns: dict[str, object] = {}
        self._seq = 0

    def __enter__(self) -> RecordingWriter:
        self._writer.open()
        return self

    def __exit__(self, exc_type, *rest) -> None:
        self._writer.close()

    # ---------------------------------------------------------------- plumbing
    def types(self, name: str):
        return self.store.types[name]

    def header(self, stamp_ns: int, frame_id: str):
        Time = self.types("builtin_interfaces/msg/Time")
        stamp = Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
        Header = self.types("std_msgs/msg/Header")
        if self.is_ros2:
            return Header(stamp=stamp, frame_id=frame_id)
        self._seq += 1
        return Header(seq=self._seq, stamp=stamp, frame_id=frame_id)

    def write(self, topic: str, msg, log_ns: int) -> None:
        """Serialise ``msg`` (a type-store message) onto ``topic`` at log time ``log_ns``."""
        msgtype = msg.__msgtype__
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self.store)
            self._conns[topic] = conn
        if self.is_ros2:
            data = self.store.serialize_cdr(msg, msgtype)
        else:
            data = self.store.serialize_ros1(msg, msgtype)
        self._writer.write(conn, int(log_ns), data)

    # ---------------------------------------------------------------- messages
    def image(
        self,
        topic: str,
        stamp_ns: int,
        image: np.ndarray,
        frame_id: str = "camera",
        encoding: str = "bgr8",
        log_ns: int | None = None,
    ) -> None:
        h, w, step, data = image_payload(image, encoding)
        msg = self.types("sensor_msgs/msg/Image")(
            header=self.header(stamp_ns, frame_id),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=step,
            data=data,
        )
        self.write(topic, msg, stamp_ns if log_ns is None else log_ns)

    def compressed_image(
        self,
        topic: str,
        stamp_ns: int,
        image: np.ndarray,
        frame_id: str = "camera",
        fmt: str = "png",
        log_ns: int | None = None,
    ) -> None:
        import cv2

        ok, buf = cv2.imencode("." + fmt, image)
        if not ok:
            raise DataError(f"{topic}: cannot encode the image as {fmt}")
        msg = self.types("sensor_msgs/msg/CompressedImage")(
            header=self.header(stamp_ns, frame_id), format=fmt, data=buf.reshape(-1)
        )
        self.write(topic, msg, stamp_ns if log_ns is None else log_ns)

    def cloud(
        self,
        topic: str,
        stamp_ns: int,
        cloud: PointCloud,
        frame_id: str = "lidar",
        big_endian: bool = False,
        pad_to: int = 0,
        log_ns: int | None = None,
    ) -> None:
        layout, step, data = pointcloud2_payload(cloud, big_endian, pad_to)
        PointField = self.types("sensor_msgs/msg/PointField")
        fields = [PointField(name=n, offset=o, datatype=t, count=1) for n, o, t in layout]
        msg = self.types("sensor_msgs/msg/PointCloud2")(
            header=self.header(stamp_ns, frame_id),
            height=1,
            width=len(cloud),
            fields=fields,
            is_bigendian=bool(big_endian),
            point_step=step,
            row_step=step * len(cloud),
            data=data,
            is_dense=True,
        )
        self.write(topic, msg, stamp_ns if log_ns is None else log_ns)

    def camera_info(
        self,
        topic: str,
        stamp_ns: int,
        camera: CameraModel,
        frame_id: str = "camera",
        log_ns: int | None = None,
    ) -> None:
        model = camera.to_dict()["distortion_model"]
        model = "equidistant" if model == "fisheye" else model
        K = camera.K.reshape(-1).astype(np.float64)
        P = np.zeros(12)
        P[[0, 1, 2, 4, 5, 6, 10]] = [K[0], K[1], K[2], K[3], K[4], K[5], 1.0]
        ROI = self.types("sensor_msgs/msg/RegionOfInterest")
        keys = ("d", "k", "r", "p") if self.is_ros2 else ("D", "K", "R", "P")
        values = (camera.D.astype(np.float64), K, np.eye(3).reshape(-1), P)
        msg = self.types("sensor_msgs/msg/CameraInfo")(
            header=self.header(stamp_ns, frame_id),
            height=camera.height,
            width=camera.width,
            distortion_model=model,
            binning_x=0,
            binning_y=0,
            roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
            **dict(zip(keys, values)),
        )
        self.write(topic, msg, stamp_ns if log_ns is None else log_ns)

    def imu(
        self,
        topic: str,
        stamp_ns: int,
        angular_velocity_rad_s,
        linear_acceleration_m_s2,
        frame_id: str = "imu",
        log_ns: int | None = None,
    ) -> None:
        V = self.types("geometry_msgs/msg/Vector3")
        Q = self.types("geometry_msgs/msg/Quaternion")
        w, a = (
            np.asarray(angular_velocity_rad_s, float),
            np.asarray(linear_acceleration_m_s2, float),
        )
        cov = np.zeros(9)
        msg = self.types("sensor_msgs/msg/Imu")(
            header=self.header(stamp_ns, frame_id),
            orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.r_[-1.0, np.zeros(8)],
            angular_velocity=V(x=w[0], y=w[1], z=w[2]),
            angular_velocity_covariance=cov,
            linear_acceleration=V(x=a[0], y=a[1], z=a[2]),
            linear_acceleration_covariance=cov,
        )
        self.write(topic, msg, stamp_ns if log_ns is None else log_ns)

    def transform_msg(self, T_parent_child: np.ndarray, parent: str, child: str, stamp_ns: int):
        from scipy.spatial.transform import Rotation

        T = np.asarray(T_parent_child, dtype=np.float64)
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        V = self.types("geometry_msgs/msg/Vector3")
        Q = self.types("geometry_msgs/msg/Quaternion")
        tr = self.types("geometry_msgs/msg/Transform")(
            translation=V(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=Q(x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        return self.types("geometry_msgs/msg/TransformStamped")(
            header=self.header(stamp_ns, parent), child_frame_id=child, transform=tr
        )

    def tf_static(
        self, stamp_ns: int, transforms: dict[tuple[str, str], np.ndarray], topic="/tf_static"
    ) -> None:
        """``tf2_msgs/TFMessage`` with ``{(parent, child): T_parent_child}`` (ROS 2 only: the
        ROS 1 type store has no tf2_msgs)."""
        if "tf2_msgs/msg/TFMessage" not in self.store.types:
            raise ConfigError("tf_static: this type store has no tf2_msgs/msg/TFMessage")
        msgs = [self.transform_msg(T, p, c, stamp_ns) for (p, c), T in transforms.items()]
        self.write(topic, self.types("tf2_msgs/msg/TFMessage")(transforms=msgs), stamp_ns)
