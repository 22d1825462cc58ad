"""One interface over bags and stamped folders: :func:`open_recording`, and decoding of a
streamed item into an image, a sweep or a camera model whatever it came from."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.errors import DataError

from .bags import Bag, TopicSummary, is_bag_path
from .pointcloud2 import Sweep, sweep_from_pointcloud2
from .stamped import StampedStream, find_streams, stream_summaries

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", "file/image")
CLOUD_TYPES = ("sensor_msgs/msg/PointCloud2", "file/cloud")
CAMERA_INFO_TYPES = ("sensor_msgs/msg/CameraInfo",)


class FolderItem:
    """One file of a stamped folder, streamed like a bag message."""

    __slots__ = ("topic", "msgtype", "index", "stamp_ns", "log_ns", "path", "stream")

    def __init__(self, stream: StampedStream, index: int):
        self.topic, self.msgtype, self.index = stream.name, f"file/{stream.kind}", index
        self.stamp_ns = self.log_ns = int(stream.stamps_ns[index])
        self.path, self.stream = stream.files[index], stream

    def message(self) -> Path:
        return self.path


class FolderRecording:
    """A stamped folder (see :mod:`~lidarcam.datasets.recordings.stamped`) as a recording."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.streams = find_streams(self.path)
        self.broken = None
        self.recovered = ""

    def __enter__(self) -> FolderRecording:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def topics(self) -> dict[str, TopicSummary]:
        return stream_summaries(self.streams)

    def scan(self, progress: bool = False) -> dict[str, TopicSummary]:
        return self.topics()

    def require(self, topics: Iterable[str]) -> None:
        missing = [t for t in topics if t and t not in self.streams]
        if missing:
            raise DataError(
                f"{self.path}: no stream {', '.join(missing)}; the folder has: "
                + ", ".join(f"{n} ({s.kind}, {len(s.files)})" for n, s in self.streams.items())
            )

    def messages(
        self, topics: Iterable[str] = (), progress: bool = False, what: str = "files"
    ) -> Iterator[FolderItem]:
        topics = list(topics) or list(self.streams)
        self.require(topics)
        items = [
            FolderItem(self.streams[t], i)
            for t in topics
            for i in range(len(self.streams[t].files))
        ]
        items.sort(key=lambda it: it.log_ns)
        if progress:
            from tqdm import tqdm

            items = tqdm(items, desc=what, unit="file", leave=False, mininterval=0.5)
        yield from items


def open_recording(path: str | os.PathLike):
    """A :class:`~lidarcam.datasets.recordings.bags.Bag` or a :class:`FolderRecording`."""
    p = Path(path)
    if not p.exists():
        raise DataError(f"{p}: recording not found")
    return Bag(p) if is_bag_path(p) else FolderRecording(p)


def check_type(rec, topic: str, allowed: tuple[str, ...], what: str) -> str:
    """The topic's type, or a DataError when it is not one of ``allowed``."""
    msgtype = rec.topics()[topic].msgtype
    if msgtype not in allowed:
        raise DataError(
            f"{rec.path}: topic {topic} is {msgtype}, expected {what} ({', '.join(allowed)})"
        )
    return msgtype


def source_of(rec, item) -> str:
    return f"{rec.path}:{item.topic}[{item.index}]"


def decode_image(rec, item) -> np.ndarray:
    """BGR / grey array of an image item (Image, CompressedImage or an image file)."""
    from .images import image_from_compressed, image_from_msg

    src = source_of(rec, item)
    if item.msgtype == "file/image":
        from lidarcam.io import read_image

        return read_image(item.path)
    if item.msgtype == "sensor_msgs/msg/CompressedImage":
        return image_from_compressed(item.message(), src)
    if item.msgtype == "sensor_msgs/msg/Image":
        return image_from_msg(item.message(), src)
    raise DataError(f"{src}: {item.msgtype} is not an image type")


def decode_sweep(rec, item) -> Sweep:
    """:class:`Sweep` of a cloud item; a KITTI sweep gets per-point times from its azimuth
    and the start / end stamps."""
    src = source_of(rec, item)
    if item.msgtype == "sensor_msgs/msg/PointCloud2":
        return sweep_from_pointcloud2(item.message(), src)
    if item.msgtype != "file/cloud":
        raise DataError(f"{src}: {item.msgtype} is not a point cloud type")
    from lidarcam.clouds import PointCloud, read_cloud

    cloud = read_cloud(item.path)
    s = item.stream
    name = ""
    if s.start_ns is not None and s.end_ns is not None and "time_s" not in cloud.fields:
        from .deskew import point_times_from_azimuth

        t0 = (int(s.start_ns[item.index]) - item.stamp_ns) * 1e-9
        t1 = (int(s.end_ns[item.index]) - item.stamp_ns) * 1e-9
        if t1 > t0:
            fields = dict(cloud.fields)
            fields["time_s"] = point_times_from_azimuth(cloud.xyz, t0, t1)
            cloud = PointCloud(cloud.xyz, fields, cloud.source)
            name = "azimuth"
    return Sweep(cloud, item.stamp_ns, item.topic, name)


def decode_camera(rec, item) -> CameraModel:
    from .messages import camera_from_info

    return camera_from_info(item.message(), source_of(rec, item))
