"""PointCloud2 of any field layout (padding, big-endian, row padding, time fields)."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from lidarcam.clouds import PointCloud
from lidarcam.datasets.recordings import pointcloud2_payload, sweep_from_pointcloud2
from lidarcam.errors import DataError

STORE = get_typestore(Stores.ROS2_HUMBLE)
STAMP = 1_700_000_000_250_000_000


def message(cloud: PointCloud, big_endian=False, pad_to=0, height=1, row_pad=0, stamp=STAMP):
    """A PointCloud2 built from the type store, serialised and read back (CDR)."""
    layout, step, data = pointcloud2_payload(cloud, big_endian, pad_to)
    T = STORE.types
    n = len(cloud)
    width = n // height
    rows = data.reshape(height, width * step)
    data = np.concatenate([rows, np.zeros((height, row_pad), np.uint8)], axis=1).reshape(-1)
    msg = T["sensor_msgs/msg/PointCloud2"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
            frame_id="lidar",
        ),
        height=height,
        width=width,
        fields=[
            T["sensor_msgs/msg/PointField"](name=a, offset=o, datatype=d, count=1)
            for a, o, d in layout
        ],
        is_bigendian=big_endian,
        point_step=step,
        row_step=width * step + row_pad,
        data=data,
        is_dense=True,
    )
    raw = STORE.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2")
    return STORE.deserialize_cdr(raw, "sensor_msgs/msg/PointCloud2")


def cloud(rng, n=64, **fields):
    return PointCloud(rng.normal(0, 3, (n, 3)), fields)


@pytest.mark.parametrize("big_endian", [False, True])
@pytest.mark.parametrize("pad_to", [0, 32])
def test_layouts_round_trip(rng, big_endian, pad_to):
    c = cloud(
        rng,
        intensity=rng.random(64).astype(np.float32),
        ring=(np.arange(64) % 16).astype(np.uint16),
    )
    s = sweep_from_pointcloud2(message(c, big_endian, pad_to))
    np.testing.assert_allclose(s.cloud.xyz, c.xyz.astype(np.float32), rtol=0, atol=0)
    np.testing.assert_array_equal(s.cloud.fields["ring"], c.fields["ring"])
    np.testing.assert_array_equal(s.cloud.fields["intensity"], c.fields["intensity"])
    assert s.stamp_ns == STAMP and s.frame_id == "lidar" and "time_s" not in s.cloud.fields


def test_organised_cloud_with_row_padding_and_nan(rng):
    c = cloud(rng, n=64, intensity=rng.random(64).astype(np.float32))
    xyz = c.xyz.copy()
    xyz[5] = np.nan  # a missing return of an organised cloud
    s = sweep_from_pointcloud2(message(PointCloud(xyz, c.fields), height=4, row_pad=12))
    assert len(s.cloud) == 63
    np.testing.assert_allclose(s.cloud.xyz[5], xyz[6].astype(np.float32))


@pytest.mark.parametrize(
    "name,values,expected",
    [
        ("time", np.linspace(0, 0.1, 64).astype(np.float32), np.linspace(0, 0.1, 64)),  # Velodyne
        (
            "t",
            np.linspace(0, 99_000_000, 64).astype(np.uint32),
            np.linspace(0, 0.099, 64),
        ),  # Ouster
        (
            "timestamp",  # Hesai: absolute float64 seconds
            STAMP * 1e-9 + np.linspace(-0.1, 0, 64),
            np.linspace(-0.1, 0, 64),
        ),
    ],
)
def test_time_fields(rng, name, values, expected):
    s = sweep_from_pointcloud2(message(cloud(rng, **{name: values})))
    assert s.time_field == name
    np.testing.assert_allclose(s.cloud.fields["time_s"], expected, atol=2e-6)


def test_time_sec_nsec_pair(rng):
    t = STAMP + np.linspace(-87_000_000, 0, 64).astype(np.int64)
    c = cloud(rng, time_sec=(t // 10**9).astype(np.uint32), time_nsec=(t % 10**9).astype(np.uint32))
    s = sweep_from_pointcloud2(message(c))
    np.testing.assert_allclose(s.cloud.fields["time_s"], np.linspace(-0.087, 0, 64), atol=1e-9)


def test_no_xyz_is_an_error(rng):
    msg = message(cloud(rng, intensity=rng.random(64).astype(np.float32)))
    msg.fields = [f for f in msg.fields if f.name != "z"]
    with pytest.raises(
        DataError, match=r"/lidar: PointCloud2 has no z field \(fields: x, y, intensity\)"
    ):
        sweep_from_pointcloud2(msg, "/lidar")


def test_short_data_is_an_error(rng):
    msg = message(cloud(rng))
    msg.data = msg.data[:100]
    with pytest.raises(DataError, match="data has 100 bytes"):
        sweep_from_pointcloud2(msg, "/lidar")


def test_unknown_datatype_is_an_error(rng):
    msg = message(cloud(rng))
    msg.fields[0].datatype = 42
    with pytest.raises(DataError, match="unknown datatype 42"):
        sweep_from_pointcloud2(msg, "/lidar")
