"""Bags written with rosbags' writers read back: topics, counts, rates, stamps, streaming,
and the bad inputs (missing topics, truncated / corrupt bags, wrong types)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.datasets.recordings import (
    Bag,
    Topics,
    decode_sweep,
    header_stamp_ns,
    open_recording,
    read_stamps,
    stamp_ns_of,
    sweep_from_pointcloud2,
)
from lidarcam.datasets.recordings.extract import check_topics
from lidarcam.errors import DataError


@pytest.mark.parametrize("storage", ["ros1", "mcap", "sqlite3"])
def test_topics_counts_rates_and_raw_stamps(small_bags, storage):
    with Bag(small_bags[storage]) as bag:
        topics = bag.scan()
        assert {t: s.count for t, s in topics.items()} == {
            "/cam/image": 6,
            "/cam/info": 6,
            "/lidar": 4,
        }
        assert topics["/cam/image"].msgtype == "sensor_msgs/msg/Image"
        assert topics["/lidar"].rate_hz == pytest.approx(10.0, rel=0.05)
        assert topics["/cam/image"].rate_hz == pytest.approx(15.0, rel=0.05)
        for item in bag.messages(["/lidar", "/cam/image"]):
            # the stamp read from the raw bytes is the deserialised header's
            assert item.stamp_ns == stamp_ns_of(item.message().header)
            assert item.log_ns - item.stamp_ns == 7_000_000


def test_header_stamp_of_short_message_is_an_error():
    with pytest.raises(DataError, match="too short for a header"):
        header_stamp_ns(b"\0" * 8, is_ros2=True)


def test_missing_topic_lists_the_topics_there_are(small_bags):
    with (
        Bag(small_bags["mcap"]) as bag,
        pytest.raises(
            DataError,
            match=r"no topic /velodyne_points; the bag has: /cam/image \(sensor_msgs/msg/Image",
        ),
    ):
        bag.require(["/velodyne_points"])


def test_topic_of_the_wrong_type_is_named(small_bags):
    with (
        open_recording(small_bags["ros1"]) as rec,
        pytest.raises(
            DataError, match="topic /cam/info is sensor_msgs/msg/CameraInfo, expected a point cloud"
        ),
    ):
        check_topics(rec, Topics("/cam/image", "/cam/info"))


def test_not_a_bag(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("hello")
    with pytest.raises(DataError, match="not a bag"):
        Bag(p)
    with pytest.raises(DataError, match="recording not found"):
        open_recording(tmp_path / "missing.bag")


def test_truncated_ros1_bag_keeps_what_was_read(small_bags, tmp_path):
    data = small_bags["ros1"].read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with Bag(cut) as bag:
        assert bag.recovered  # no index: read front to back
        items = list(bag.messages(["/cam/image", "/lidar"]))
        assert bag.broken is not None
        assert "file ends inside" in bag.broken.reason and "at byte" in bag.broken.reason
        assert 0 < len(items) < 10
        # what was read decodes
        sweeps = [decode_sweep(bag, i) for i in items if i.topic == "/lidar"]
        assert all(len(s.cloud) == 200 for s in sweeps)
    assert "broken after" in bag.broken.describe(str(cut))


def test_garbage_ros1_bag_is_one_error(tmp_path):
    p = tmp_path / "junk.bag"
    p.write_bytes(b"#ROSBAG V2.0\n" + b"\x07" * 100)
    with pytest.raises(DataError, match="junk.bag: cannot open the bag"):
        Bag(p).open()


def test_corrupt_mcap_is_one_error_or_a_break(small_bags, tmp_path):
    src = small_bags["mcap"]
    dst = tmp_path / "bad_mcap"
    shutil.copytree(src, dst)
    mcap = next(dst.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    mcap.write_bytes(bytes(data[: len(data) // 2]))
    try:
        with Bag(dst) as bag:
            items = list(bag.messages())
        assert bag.broken is not None and len(items) < 16
    except DataError as exc:
        assert str(exc).startswith(str(dst))


def test_non_monotonic_stamps_are_reported(make_small_bag, tmp_path):
    from lidarcam.clouds import PointCloud
    from lidarcam.datasets.recordings import RecordingWriter

    path = tmp_path / "back.bag"
    with RecordingWriter(path) as w:
        for k, stamp in enumerate([3, 1, 2]):
            t = 1_700_000_000_000_000_000 + stamp * 100_000_000
            w.cloud("/lidar", t, PointCloud(np.zeros((3, 3)) + k), log_ns=t + k * 10**9)
    with open_recording(path) as rec:
        table = read_stamps(rec, Topics("/lidar", "/lidar"))
    assert any("is not after the previous" in p for p in table.problems)


def test_real_luminar_ros1_bag():
    """The real lz4-chunked ROS 1 bag: 5 sweeps, per-point time_sec / time_nsec."""
    path = shared_path("data", "recordings", "embag_luminar", "test", "test.bag")
    with Bag(path) as bag:
        topics = bag.topics()
        assert topics["/luminar_pointcloud"].count == 5
        sweeps = [
            sweep_from_pointcloud2(m.message()) for m in bag.messages(["/luminar_pointcloud"])
        ]
    assert len(sweeps) == 5
    sizes = [len(s.cloud) for s in sweeps]
    assert all(35_000 < n < 37_000 for n in sizes)
    for s in sweeps:
        t = s.cloud.fields["time_s"]
        assert s.time_field == "time_sec/time_nsec"
        assert t.max() == pytest.approx(0.0, abs=1e-6)  # the sweep ends at the header stamp
        assert t.max() - t.min() == pytest.approx(0.0877, abs=0.0005)
        assert np.isfinite(s.cloud.xyz).all()


def test_unknown_message_type(tmp_path):
    """A topic of a custom type: named in the error when asked for as a cloud; its
    messages still decode from the definition the bag carries."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg("uint32 counter\nstring note", "my_msgs/msg/Blob"))
    path = tmp_path / "custom"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/blob", "my_msgs/msg/Blob", typestore=store)
        msg = store.types["my_msgs/msg/Blob"](counter=7, note="hi")
        w.write(conn, 10**18, store.serialize_cdr(msg, "my_msgs/msg/Blob"))
    with open_recording(path) as rec:
        with pytest.raises(DataError, match="topic /blob is my_msgs/msg/Blob, expected an image"):
            check_topics(rec, Topics("/blob", "/blob"))
        (item,) = list(rec.messages(["/blob"]))
        assert item.message().counter == 7
        item.raw = b"\x00\x01\x00\x00"  # cut: the one message cannot be decoded
        with pytest.raises(
            DataError, match=r"/blob message 0 \(my_msgs/msg/Blob\) cannot be decoded"
        ):
            item.message()
