"""ROS 1 (``.bag``) and ROS 2 (``.db3``, ``.mcap`` or a bag folder) recordings read with
``rosbags``, without ROS: the topic table, and messages streamed one at a time.

Streaming: :meth:`Bag.messages` yields :class:`BagMessage` items holding the serialised
bytes; a message is deserialised only when :meth:`BagMessage.message` is called, and its
header stamp is read straight from the bytes (:func:`header_stamp_ns`), so a pass that only
needs stamps costs one read of the file and memory stays flat with the bag's size.

A bag that breaks while it is read (truncated, a corrupt chunk) ends the stream early:
:attr:`Bag.broken` then says after which message and why, and what was read is kept.
"""

from __future__ import annotations

import logging
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from lidarcam.errors import DataError, LidarcamError

log = logging.getLogger(__name__)

BAG_SUFFIXES = (".bag", ".db3", ".mcap")

# message types whose serialised form starts with std_msgs/Header (stamp readable raw)
HEADER_FIRST = {
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/PointCloud2",
    "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/Imu",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/TwistStamped",
}


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a recording.

    Attributes:
        name, msgtype: topic and ROS 2-style type name (``sensor_msgs/msg/Image``).
        count: number of messages.
        start_ns, end_ns: first and last log (receive) time, ns; None when not scanned.
        rate_hz: (count - 1) / (end - start), None with fewer than 2 messages.
    """

    name: str
    msgtype: str
    count: int
    start_ns: int | None = None
    end_ns: int | None = None

    @property
    def rate_hz(self) -> float | None:
        if self.start_ns is None or self.end_ns is None or self.count < 2:
            return None
        span = (self.end_ns - self.start_ns) * 1e-9
        return (self.count - 1) / span if span > 0 else None


@dataclass(frozen=True)
class Broken:
    """Where a recording stopped being readable: after ``messages_read`` messages (the
    last at log time ``last_log_ns``), with the reader's ``reason``."""

    messages_read: int
    last_log_ns: int | None
    reason: str

    def describe(self, source: str) -> str:
        at = "" if self.last_log_ns is None else f" (log time {self.last_log_ns * 1e-9:.3f} s)"
        return (
            f"{source}: broken after {self.messages_read} messages{at}: {self.reason}; "
            "the messages before are kept"
        )


class BagMessage:
    """One message of a bag: topic, type, log time and the serialised bytes.

    ``index`` counts the messages of its topic from 0 (stable between passes).
    """

    __slots__ = ("topic", "msgtype", "log_ns", "index", "raw", "_bag")

    def __init__(self, topic: str, msgtype: str, log_ns: int, index: int, raw, bag: Bag):
        self.topic, self.msgtype, self.log_ns, self.index = topic, msgtype, log_ns, index
        self.raw, self._bag = raw, bag

    @property
    def stamp_ns(self) -> int:
        """Header stamp (ns) read from the bytes; the log time for header-less types."""
        if self.msgtype in HEADER_FIRST:
            return header_stamp_ns(self.raw, self._bag.is_ros2)
        return self.log_ns

    def message(self):
        """The deserialised message (rosbags dataclass)."""
        return self._bag.deserialize(self)


def header_stamp_ns(raw, is_ros2: bool) -> int:
    """Header stamp (ns) of a serialised message that starts with ``std_msgs/Header``.

    ROS 1: ``seq`` u32, ``stamp.secs`` u32, ``stamp.nsecs`` u32 (little-endian); ROS 2 CDR:
    4-byte encapsulation header (byte 1: 0 big-endian, 1 little-endian), ``sec`` i32,
    ``nanosec`` u32.
    """
    buf = memoryview(raw)
    if is_ros2:
        if len(buf) < 12:
            raise DataError(f"message too short for a header ({len(buf)} bytes)")
        order = "<" if buf[1] & 1 else ">"
        sec, nsec = struct.unpack_from(order + "iI", buf, 4)
    else:
        if len(buf) < 12:
            raise DataError(f"message too short for a header ({len(buf)} bytes)")
        sec, nsec = struct.unpack_from("<II", buf, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def is_bag_path(path: str | os.PathLike) -> bool:
    """A ``.bag``/``.db3``/``.mcap`` file or a ROS 2 bag folder (``metadata.yaml``)."""
    p = Path(path)
    return (p.is_file() and p.suffix in BAG_SUFFIXES) or (p / "metadata.yaml").is_file()


class Bag:
    """A ROS 1 or ROS 2 bag opened with rosbags' ``AnyReader`` (a context manager).

    Args:
        path: ``.bag`` file, ROS 2 bag folder, or a ``.db3``/``.mcap`` storage file.
    Raises:
        DataError: missing, or not a bag rosbags can open (the reason is given).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.exists():
            raise DataError(f"{self.path}: recording not found")
        if not is_bag_path(self.path):
            raise DataError(
                f"{self.path}: not a bag (expected a .bag, .db3 or .mcap file or a ROS 2 bag "
                "folder with metadata.yaml)"
            )
        self.is_ros2 = not (self.path.is_file() and self.path.suffix == ".bag")
        self.broken: Broken | None = None
        self._reader = None
        self.recovered = ""  # why the bag is read without its index (a damaged ROS 1 bag)
        self._scan_conns: dict = {}
        self._scan_topics: dict[str, TopicSummary] | None = None
        self._scan_store = None

    # ---------------------------------------------------------------- open / close
    def __enter__(self) -> Bag:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_HUMBLE if self.is_ros2 else Stores.ROS1_NOETIC)
        try:
            reader = AnyReader([self.path], default_typestore=store)
            reader.open()
        except LidarcamError:
            raise
        except Exception as exc:  # rosbags raises several types; all mean "cannot read"
            if self.is_ros2:
                raise DataError(f"{self.path}: cannot open the bag ({_reason(exc)})") from None
            self._open_scanning(_reason(exc))
            return
        self._reader = reader

    def _open_scanning(self, why: str) -> None:
        """A ROS 1 bag rosbags cannot open (no index: cut short): read it front to back."""
        from .ros1_scan import Truncated, scan_ros1

        counts: dict[str, list] = {}
        conns: dict = {}
        broken = None
        n, last = 0, None
        try:
            for conn, log_ns, _ in scan_ros1(self.path, conns):
                entry = counts.setdefault(conn.topic, [conn.msgtype, 0, log_ns, log_ns])
                entry[1] += 1
                entry[3] = log_ns
                n, last = n + 1, log_ns
        except Truncated as exc:
            broken = Broken(n, last, str(exc))
        if not conns:
            raise DataError(
                f"{self.path}: cannot open the bag ({why}); no message could be read"
                + (f" ({broken.reason})" if broken else "")
            )
        self.recovered = why
        self._scan_conns = conns
        self._scan_topics = {
            t: TopicSummary(t, v[0], v[1], v[2], v[3]) for t, v in sorted(counts.items())
        }
        for c in conns.values():
            self._scan_topics.setdefault(c.topic, TopicSummary(c.topic, c.msgtype, 0))
        self.broken = broken
        log.warning(
            "%s: %s; read without the index: %s",
            self.path,
            why,
            broken.describe(str(self.path)) if broken else "complete",
        )

    def close(self) -> None:
        self._scan_topics = None
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @property
    def reader(self):
        if self._reader is None and self._scan_topics is None:
            self.open()
        return self._reader

    # ---------------------------------------------------------------- contents
    def topics(self) -> dict[str, TopicSummary]:
        """Topics with types and counts (from the bag's index; no times)."""
        reader = self.reader
        if reader is None:
            return dict(self._scan_topics)
        return {
            name: TopicSummary(name, info.msgtype or "?", int(info.msgcount))
            for name, info in sorted(reader.topics.items())
        }

    def msgtype(self, topic: str) -> str:
        return self.topics()[topic].msgtype

    def require(self, topics: Iterable[str]) -> None:
        """Raise DataError naming the topics that are not in the bag and listing those that are."""
        have = self.topics()
        missing = [t for t in topics if t and t not in have]
        if missing:
            listing = ", ".join(f"{t} ({s.msgtype}, {s.count})" for t, s in have.items())
            raise DataError(
                f"{self.path}: no topic {', '.join(missing)}; the bag has: {listing or 'none'}"
            )

    def messages(
        self, topics: Iterable[str] = (), progress: bool = False, what: str = "messages"
    ) -> Iterator[BagMessage]:
        """Stream the messages of ``topics`` (all when empty) in log-time order.

        The stream ends early when the bag breaks; :attr:`broken` then says where.
        """
        topics = list(topics)
        if topics:
            self.require(topics)
        reader = self.reader
        have = self.topics()
        total = sum(s.count for t, s in have.items() if not topics or t in topics)
        counters: dict[str, int] = {}
        self.broken = None
        n, last = 0, None
        bar = _progress(total, what, progress)
        try:
            if reader is None:
                stream = self._scanned(set(topics))
            else:
                conns = [c for c in reader.connections if not topics or c.topic in topics]
                stream = reader.messages(connections=conns)
            while True:
                try:
                    conn, log_ns, raw = next(stream)
                except StopIteration:
                    break
                except _Stop as stop:
                    self.broken = Broken(n, last, stop.reason)
                    break
                except LidarcamError:
                    raise
                except Exception as exc:  # a reader error mid-stream: keep what was read
                    self.broken = Broken(n, last, _reason(exc))
                    log.warning("%s", self.broken.describe(str(self.path)))
                    break
                i = counters.get(conn.topic, 0)
                counters[conn.topic] = i + 1
                n, last = n + 1, int(log_ns)
                bar.update(1)
                yield BagMessage(conn.topic, conn.msgtype, int(log_ns), i, raw, self)
        finally:
            bar.close()

    def _scanned(self, topics: set[str]):
        from .ros1_scan import Truncated, scan_ros1

        try:
            for conn, log_ns, raw in scan_ros1(self.path, {}):
                if not topics or conn.topic in topics:
                    yield conn, log_ns, raw
        except Truncated as exc:
            raise _Stop(str(exc)) from None

    def deserialize(self, item: BagMessage):
        try:
            reader = self.reader
            if reader is None:
                from .ros1_scan import typestore_for

                if self._scan_store is None:
                    self._scan_store = typestore_for(self._scan_conns)
                return self._scan_store.deserialize_ros1(item.raw, item.msgtype)
            return reader.deserialize(item.raw, item.msgtype)
        except LidarcamError:
            raise
        except Exception as exc:
            raise DataError(
                f"{self.path}: {item.topic} message {item.index} ({item.msgtype}) cannot be "
                f"decoded ({_reason(exc)})"
            ) from None

    def scan(self, progress: bool = False) -> dict[str, TopicSummary]:
        """Topics with counts and first/last log times (one pass over the bag, no decoding)."""
        first: dict[str, int] = {}
        lastd: dict[str, int] = {}
        counts: dict[str, int] = {}
        types = {t: s.msgtype for t, s in self.topics().items()}
        for m in self.messages(progress=progress, what="scanning"):
            first.setdefault(m.topic, m.log_ns)
            lastd[m.topic] = m.log_ns
            counts[m.topic] = counts.get(m.topic, 0) + 1
        return {
            t: TopicSummary(t, types[t], counts.get(t, 0), first.get(t), lastd.get(t))
            for t in types
        }


class _Stop(Exception):
    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _reason(exc: BaseException) -> str:
    text = " ".join(str(a) for a in exc.args) if exc.args else type(exc).__name__
    return text.strip().splitlines()[0] if text.strip() else type(exc).__name__


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, what: str, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=what, unit="msg", leave=False, mininterval=0.5)
