"""``sensor_msgs/PointCloud2`` <-> :class:`lidarcam.clouds.PointCloud`, any field layout.

The fields are read by name and offset (padding, ``row_step`` and big-endian data
honoured): ``x y z`` (required), every other scalar field kept (``intensity``, ``ring``, ...).
The per-point time is found under its common names (Velodyne ``time`` float32 s from the
stamp, Ouster ``t`` uint32 ns from the stamp, Hesai / Livox ``timestamp`` float64 absolute,
Luminar ``time_sec`` + ``time_nsec`` absolute; see
:func:`lidarcam.datasets.recordings.deskew.time_field_name`) and added as one more field,
``time_s``: seconds relative to the header stamp (negative = before it). The message's own
fields are kept as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.clouds import PointCloud
from lidarcam.errors import DataError

# sensor_msgs/PointField datatypes
POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
DTYPE_POINTFIELD = {v: k for k, v in POINTFIELD_DTYPES.items()}


@dataclass(frozen=True)
class Sweep:
    """One LiDAR sweep from a PointCloud2.

    Attributes:
        cloud: points (``xyz`` float64 metres) and fields; ``fields["time_s"]`` (float64, s
            relative to ``stamp_ns``) when the message had a time field.
        stamp_ns: header stamp, ns.
        frame_id: header frame.
        time_field: the message's time field name(s) (``""`` when none).
    """

    cloud: PointCloud
    stamp_ns: int
    frame_id: str
    time_field: str = ""


def stamp_ns_of(header) -> int:
    """ns of a rosbags ``std_msgs/Header`` (ROS 1 ``secs/nsecs`` or ROS 2 ``sec/nanosec``)."""
    st = header.stamp
    sec = getattr(st, "sec", None)
    if sec is None:
        sec = st.secs
    nsec = getattr(st, "nanosec", None)
    if nsec is None:
        nsec = getattr(st, "nsecs", 0)
    return int(sec) * 1_000_000_000 + int(nsec)


def structured_points(msg, source: str = "PointCloud2") -> np.ndarray:
    """The message's points as a numpy structured array (one record per point, a view)."""
    fields = list(msg.fields)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in fields:
        code = POINTFIELD_DTYPES.get(int(f.datatype))
        if code is None:
            raise DataError(f"{source}: field {f.name!r} has unknown datatype {f.datatype}")
        count = max(int(f.count), 1)
        names.append(f.name)
        formats.append((order + code, (count,)) if count > 1 else order + code)
        offsets.append(int(f.offset))
    step = int(msg.point_step)
    try:
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    except (ValueError, TypeError) as exc:
        raise DataError(f"{source}: fields do not fit point_step {step} ({exc})") from None
    width, height, row_step = int(msg.width), int(msg.height), int(msg.row_step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if row_step < width * step:
        raise DataError(f"{source}: row_step {row_step} < width {width} x point_step {step}")
    if data.size < height * row_step - (row_step - width * step):
        raise DataError(
            f"{source}: data has {data.size} bytes, expected {height} rows of {row_step}"
        )
    if height == 0 or width == 0:
        return np.zeros(0, dtype=dtype)
    if row_step == width * step:
        return data[: height * row_step].view(dtype)
    rows = [data[r * row_step : r * row_step + width * step].view(dtype) for r in range(height)]
    return np.concatenate(rows)


def sweep_from_pointcloud2(msg, source: str = "PointCloud2", keep_invalid: bool = False) -> Sweep:
    """A :class:`Sweep` from a deserialised ``sensor_msgs/PointCloud2``.

    Args:
        msg: the message (rosbags dataclass, ROS 1 or ROS 2).
        source: name for messages (bag and topic).
        keep_invalid: keep points with non-finite x/y/z (dropped by default, as dense
            organised clouds mark missing returns with NaN).
    Raises:
        DataError: no x/y/z fields, an unknown field type, or data shorter than declared.
    """
    stamp = stamp_ns_of(msg.header)
    names = [f.name for f in msg.fields]
    missing = [n for n in ("x", "y", "z") if n not in names]
    if missing:
        raise DataError(
            f"{source}: PointCloud2 has no {'/'.join(missing)} field (fields: "
            f"{', '.join(names) or 'none'})"
        )
    pts = structured_points(msg, source)
    xyz = np.stack([pts[n].astype(np.float64) for n in ("x", "y", "z")], axis=1)
    fields: dict[str, np.ndarray] = {}
    for name in names:
        if name in ("x", "y", "z") or pts.dtype[name].shape:
            continue
        arr = pts[name]
        fields[name] = arr.astype(arr.dtype.newbyteorder("="))
    time_s, time_name = relative_point_times_s(fields, stamp, source)
    if time_s is not None:
        fields["time_s"] = time_s
    if not keep_invalid:
        ok = np.isfinite(xyz).all(axis=1)
        if not ok.all():
            xyz = xyz[ok]
            fields = {k: v[ok] for k, v in fields.items()}
    return Sweep(PointCloud(xyz, fields, source), stamp, str(msg.header.frame_id), time_name)


def relative_point_times_s(
    fields: dict[str, np.ndarray], stamp_ns: int, source: str = "PointCloud2"
) -> tuple[np.ndarray | None, str]:
    """Per-point times in seconds relative to ``stamp_ns`` from the time field (read by
    :func:`lidarcam.datasets.recordings.deskew.point_times_s`), and the field's name.

    Returns (None, "") when there is no time field.
    """
    from .deskew import point_times_s, time_field_name

    name = time_field_name(fields)
    if name is None:
        return None, ""
    stamp_s = stamp_ns * 1e-9
    if name == "time_sec":  # exact integer arithmetic (float64 epoch seconds lose ~0.1 us)
        sec = fields["time_sec"].astype(np.int64) - stamp_ns // 1_000_000_000
        nsec = fields["time_nsec"].astype(np.int64) - stamp_ns % 1_000_000_000
        return sec.astype(np.float64) + nsec * 1e-9, "time_sec/time_nsec"
    try:
        return point_times_s(fields, stamp_s, name) - stamp_s, name
    except DataError as exc:
        raise DataError(f"{source}: {exc}") from None


def pointcloud2_fields(cloud: PointCloud) -> list[tuple[str, int, int]]:
    """(name, offset, datatype) for :func:`pointcloud2_payload`: x y z float32 then fields."""
    out, offset = [], 0
    for name, arr in [("x", None), ("y", None), ("z", None), *cloud.fields.items()]:
        code = "f4" if arr is None else np.asarray(arr).dtype.str[1:]
        if code not in DTYPE_POINTFIELD:
            code = "f8" if np.asarray(arr).dtype.kind == "f" else "f4"
        out.append((name, offset, DTYPE_POINTFIELD[code]))
        offset += np.dtype(code).itemsize
    return out


def pointcloud2_payload(
    cloud: PointCloud, big_endian: bool = False, pad_to: int = 0
) -> tuple[list[tuple[str, int, int]], int, np.ndarray]:
    """Fields, point_step and the (N * point_step,) uint8 data of ``cloud`` as a PointCloud2.

    ``pad_to`` rounds point_step up (drivers pad to 16 or 32 bytes).
    """
    layout = pointcloud2_fields(cloud)
    order = ">" if big_endian else "<"
    end = layout[-1][1] + np.dtype(POINTFIELD_DTYPES[layout[-1][2]]).itemsize
    step = max(end, pad_to) if pad_to else end
    dtype = np.dtype(
        {
            "names": [n for n, _, _ in layout],
            "formats": [order + POINTFIELD_DTYPES[t] for _, _, t in layout],
            "offsets": [o for _, o, _ in layout],
            "itemsize": step,
        }
    )
    rec = np.zeros(len(cloud), dtype=dtype)
    for i, axis in enumerate("xyz"):
        rec[axis] = cloud.xyz[:, i]
    for name, arr in cloud.fields.items():
        rec[name] = arr
    return layout, step, rec.view(np.uint8).reshape(-1)
