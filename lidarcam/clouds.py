"""Point-cloud files: PCD (ascii, binary, binary_compressed), PLY, KITTI ``.bin``, ``.npy``.

Every reader returns a :class:`PointCloud`: ``xyz`` (N, 3) float64 metres in the sensor's
frame, plus every other per-point field of the file (intensity, ring, time, ...) by name.
"""

from __future__ import annotations

import logging
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarcam.errors import ConfigError, DataError

log = logging.getLogger(__name__)

CLOUD_SUFFIXES = (".pcd", ".ply", ".bin", ".npy")


@dataclass(frozen=True)
class PointCloud:
    """A point cloud: ``xyz`` (N, 3) float64 metres and extra per-point ``fields`` (N,)."""

    xyz: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    source: str | None = None

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    def select(self, mask_or_index: np.ndarray) -> PointCloud:
        """A new cloud with the points picked by a boolean mask or an index array."""
        return PointCloud(
            self.xyz[mask_or_index],
            {k: v[mask_or_index] for k, v in self.fields.items()},
            self.source,
        )

    def as_array(self, names: tuple[str, ...] = ("intensity",)) -> np.ndarray:
        """(N, 3 + len(names)) float64: xyz then the named fields (missing ones as 0)."""
        cols = [self.xyz] + [
            self.fields.get(n, np.zeros(len(self))).astype(np.float64)[:, None] for n in names
        ]
        return np.hstack(cols)


def correct_ring_ranges(cloud: PointCloud, corrections: dict[int, float]) -> PointCloud:
    """A copy of ``cloud`` with each ring's ranges corrected: ``range + corrections[ring]``
    along each point's ray (``ring`` field needed; rings without a correction are left as
    they are). The calibration estimates them (``extrinsics.yaml``,
    ``lidar_ring_corrections``; see :func:`lidarcam.io.read_ring_corrections`)."""
    if "ring" not in cloud.fields:
        raise DataError(f"{cloud.source or 'cloud'}: no ring field: ring corrections need one")
    ring = np.asarray(cloud.fields["ring"]).astype(np.int64)
    table = np.zeros(max(int(ring.max(initial=0)), max(corrections, default=0)) + 1)
    for k, v in corrections.items():
        if k >= 0:
            table[k] = v
    xyz = np.asarray(cloud.xyz, dtype=np.float64)
    r = np.linalg.norm(xyz, axis=1)
    scale = np.where(r > 0, (r + table[ring]) / np.maximum(r, 1e-12), 1.0)
    return PointCloud(xyz * scale[:, None], cloud.fields, cloud.source)


def read_cloud(
    path: str | os.PathLike,
    nonfinite: str = "error",
    bin_columns: int = 4,
    bin_fields: tuple[str, ...] | None = None,
) -> PointCloud:
    """Read a point cloud file, choosing the reader by suffix.

    Args:
        path: ``.pcd``, ``.ply``, ``.bin`` (float32 records) or ``.npy`` ((N, >=3) array).
        nonfinite: what to do with NaN/inf coordinates: ``"error"`` raises DataError,
            ``"drop"`` removes those points (organised ROS clouds pad with NaN).
        bin_columns: float32 values per point in a ``.bin`` (KITTI: 4 = x y z intensity).
        bin_fields: names of the columns after x y z in a ``.bin`` (default: intensity,
            then time, then c5, c6, ...).

    Raises:
        DataError: missing file, unknown suffix, malformed content, empty cloud,
            non-finite points with ``nonfinite="error"``.
        ConfigError: ``nonfinite`` not "error"/"drop", ``bin_fields`` not
            ``bin_columns - 3`` names.
    """
    path = Path(path)
    if nonfinite not in ("error", "drop"):
        raise ConfigError(f"{path}: nonfinite must be 'error' or 'drop', got {nonfinite!r}")
    if not path.is_file():
        raise DataError(f"{path}: point-cloud file not found")
    suffix = path.suffix.lower()
    if suffix == ".pcd":
        xyz, fields = _read_pcd(path)
    elif suffix == ".ply":
        xyz, fields = _read_ply(path)
    elif suffix == ".bin":
        xyz, fields = _read_bin(path, bin_columns, bin_fields)
    elif suffix == ".npy":
        xyz, fields = _read_npy(path)
    else:
        raise DataError(
            f"{path}: unknown point-cloud suffix {suffix!r}, expected one of "
            f"{', '.join(CLOUD_SUFFIXES)}"
        )
    return _finish(path, xyz, fields, nonfinite)


def _finish(path: Path, xyz: np.ndarray, fields: dict, nonfinite: str) -> PointCloud:
    if xyz.shape[0] == 0:
        raise DataError(f"{path}: the cloud has no points")
    finite = np.isfinite(xyz).all(axis=1)
    if not finite.all():
        n_bad = int((~finite).sum())
        if nonfinite == "error":
            raise DataError(
                f"{path}: {n_bad} of {len(finite)} points have NaN/inf coordinates "
                "(pass nonfinite='drop' to discard them)"
            )
        xyz = xyz[finite]
        fields = {k: v[finite] for k, v in fields.items()}
        if xyz.shape[0] == 0:
            raise DataError(f"{path}: every point has NaN/inf coordinates")
    return PointCloud(np.ascontiguousarray(xyz, dtype=np.float64), fields, str(path))


# ---------------------------------------------------------------- KITTI .bin / .npy


def _read_bin(path: Path, columns: int, names: tuple[str, ...] | None):
    size = path.stat().st_size
    record = 4 * columns
    if size % record:
        raise DataError(
            f"{path}: size {size} bytes is not a multiple of {record} "
            f"({columns} float32 values per point)"
        )
    data = np.fromfile(path, dtype="<f4").reshape(-1, columns)
    default = ("intensity", "time") + tuple(f"c{i}" for i in range(5, columns + 1))
    names = names if names is not None else default[: columns - 3]
    if len(names) != columns - 3:
        raise ConfigError(
            f"{path}: bin_fields needs {columns - 3} names (bin_columns {columns} minus x y z), "
            f"got {len(names)}"
        )
    fields = {n: data[:, 3 + i].copy() for i, n in enumerate(names)}
    return data[:, :3].astype(np.float64), fields


def _read_npy(path: Path):
    try:
        data = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise DataError(f"{path}: not a plain .npy array ({exc})") from exc
    if data.dtype.names:  # structured array with named fields
        names = data.dtype.names
        if not {"x", "y", "z"} <= set(names):
            raise DataError(f"{path}: structured array without x, y, z fields: {names}")
        xyz = np.stack([data["x"], data["y"], data["z"]], axis=1).astype(np.float64)
        return xyz, {n: np.asarray(data[n]) for n in names if n not in "xyz"}
    if data.ndim != 2 or data.shape[1] < 3:
        raise DataError(f"{path}: expected an (N, >=3) array, got shape {data.shape}")
    fields = {
        ("intensity" if i == 3 else f"c{i + 1}"): data[:, i].copy() for i in range(3, data.shape[1])
    }
    return data[:, :3].astype(np.float64), fields


# ---------------------------------------------------------------- PCD

_PCD_TYPES = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
}


def _read_pcd(path: Path):
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    offset = 0
    while True:
        end = raw.find(b"\n", offset)
        if end < 0:
            raise DataError(f"{path}: PCD header has no DATA line")
        line = raw[offset:end].decode("ascii", errors="replace").strip()
        offset = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        header[key.upper()] = values
        if key.upper() == "DATA":
            break
    try:
        names = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(names))]
        n_points = (
            int(header["POINTS"][0])
            if "POINTS" in header
            else (int(header["WIDTH"][0]) * int(header["HEIGHT"][0]))
        )
        kind = header["DATA"][0].lower()
    except (KeyError, ValueError, IndexError) as exc:
        raise DataError(f"{path}: malformed PCD header ({exc!r})") from exc
    if not (len(names) == len(sizes) == len(types) == len(counts)):
        raise DataError(f"{path}: PCD header FIELDS/SIZE/TYPE/COUNT lengths differ")
    if not {"x", "y", "z"} <= set(names):
        raise DataError(f"{path}: PCD has no x, y, z fields (fields: {names})")
    try:
        dtypes = [np.dtype("<" + _PCD_TYPES[(t.upper(), s)]) for t, s in zip(types, sizes)]
    except KeyError as exc:
        raise DataError(f"{path}: unsupported PCD field type/size {exc}") from exc
    # Split multi-count fields into name, name_1, ...; skip padding fields named "_".
    columns: list[tuple[str, np.dtype]] = []
    for name, dt, count in zip(names, dtypes, counts):
        for i in range(count):
            columns.append((name if i == 0 else f"{name}_{i}", dt))
    body = raw[offset:]
    if kind == "ascii":
        arrays = _pcd_ascii(path, body, columns, n_points)
    elif kind == "binary":
        dtype = np.dtype([(f"f{i}", dt) for i, (_, dt) in enumerate(columns)])
        need = dtype.itemsize * n_points
        if len(body) < need:
            raise DataError(
                f"{path}: binary PCD body has {len(body)} bytes, header promises {need}"
            )
        rec = np.frombuffer(body[:need], dtype=dtype)
        arrays = [rec[f"f{i}"].copy() for i in range(len(columns))]
    elif kind == "binary_compressed":
        arrays = _pcd_compressed(path, body, columns, n_points)
    else:
        raise DataError(f"{path}: unknown PCD DATA kind {kind!r}")
    by_name = {name: arr for (name, _), arr in zip(columns, arrays) if name != "_"}
    xyz = np.stack([by_name.pop("x"), by_name.pop("y"), by_name.pop("z")], axis=1)
    return xyz.astype(np.float64), by_name


def _pcd_ascii(path: Path, body: bytes, columns, n_points: int):
    text = body.decode("ascii", errors="replace").split()
    n_cols = len(columns)
    if len(text) < n_points * n_cols:
        raise DataError(
            f"{path}: ascii PCD has {len(text)} values, header promises "
            f"{n_points} points x {n_cols} fields"
        )
    try:
        table = np.array(text[: n_points * n_cols], dtype=np.float64).reshape(n_points, n_cols)
    except ValueError as exc:
        raise DataError(f"{path}: non-numeric value in ascii PCD body ({exc})") from exc
    return [table[:, i].astype(dt) for i, (_, dt) in enumerate(columns)]


def _pcd_compressed(path: Path, body: bytes, columns, n_points: int):
    if len(body) < 8:
        raise DataError(f"{path}: binary_compressed PCD body is truncated")
    compressed_size, raw_size = struct.unpack("<II", body[:8])
    data = lzf_decompress(body[8 : 8 + compressed_size], raw_size)
    if len(data) != raw_size:
        raise DataError(f"{path}: LZF data decompressed to {len(data)} bytes, expected {raw_size}")
    need = sum(dt.itemsize for _, dt in columns) * n_points
    if need > len(data):
        raise DataError(
            f"{path}: binary_compressed PCD holds {len(data)} bytes, the header promises {need}"
        )
    arrays, pos = [], 0
    for _, dt in columns:  # column-major: all values of one field, then the next
        n_bytes = dt.itemsize * n_points
        arrays.append(np.frombuffer(data[pos : pos + n_bytes], dtype=dt).copy())
        pos += n_bytes
    return arrays


def lzf_decompress(data: bytes, expected_size: int) -> bytes:
    """Decompress LZF (liblzf) data, as used by PCD ``binary_compressed``."""
    out = bytearray(expected_size)
    i_in, i_out, n_in = 0, 0, len(data)
    try:
        while i_in < n_in:
            ctrl = data[i_in]
            i_in += 1
            if ctrl < 32:  # literal run of ctrl + 1 bytes
                length = ctrl + 1
                out[i_out : i_out + length] = data[i_in : i_in + length]
                i_in += length
                i_out += length
            else:  # back reference
                length = ctrl >> 5
                ref = i_out - ((ctrl & 0x1F) << 8) - 1
                if length == 7:
                    length += data[i_in]
                    i_in += 1
                ref -= data[i_in]
                i_in += 1
                length += 2
                if ref < 0:
                    raise DataError("corrupt LZF stream (back reference before start)")
                for _ in range(length):  # may overlap, so byte by byte
                    out[i_out] = out[ref]
                    i_out += 1
                    ref += 1
    except IndexError as exc:
        raise DataError("corrupt or truncated LZF stream") from exc
    return bytes(out[:i_out])


def lzf_compress_literal(data: bytes) -> bytes:
    """A valid (uncompressed, literal-only) LZF stream of ``data``; for writing PCDs."""
    out = bytearray()
    for start in range(0, len(data), 32):
        chunk = data[start : start + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def write_pcd(path: str | os.PathLike, cloud: PointCloud, data: str = "binary") -> Path:
    """Write a PCD (``ascii``, ``binary`` or ``binary_compressed``) with every field, atomically."""
    from lidarcam.io import atomic_path

    if data not in ("ascii", "binary", "binary_compressed"):
        raise ConfigError(f"{path}: data must be ascii, binary or binary_compressed, got {data!r}")
    names = ["x", "y", "z", *cloud.fields]
    arrays = [
        cloud.xyz[:, 0].astype("<f4"),
        cloud.xyz[:, 1].astype("<f4"),
        cloud.xyz[:, 2].astype("<f4"),
    ]
    for name in cloud.fields:
        arr = np.asarray(cloud.fields[name])
        arrays.append(
            arr.astype(arr.dtype.newbyteorder("<"))
            if arr.dtype.kind in "uif"
            else arr.astype("<f4")
        )
    type_of = {"f": "F", "u": "U", "i": "I"}
    n = len(cloud)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(names)}\n"
        f"SIZE {' '.join(str(a.dtype.itemsize) for a in arrays)}\n"
        f"TYPE {' '.join(type_of[a.dtype.kind] for a in arrays)}\n"
        f"COUNT {' '.join('1' for _ in arrays)}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    )
    if data == "ascii":
        body = "\n".join(" ".join(repr(a[i].item()) for a in arrays) for i in range(n))
        payload = header.encode() + body.encode() + b"\n"
    elif data == "binary":
        rec = np.empty(n, dtype=[(f"f{i}", a.dtype) for i, a in enumerate(arrays)])
        for i, a in enumerate(arrays):
            rec[f"f{i}"] = a
        payload = header.encode() + rec.tobytes()
    else:  # binary_compressed
        raw = b"".join(a.tobytes() for a in arrays)
        comp = lzf_compress_literal(raw)
        payload = header.encode() + struct.pack("<II", len(comp), len(raw)) + comp
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)
    return path


def write_bin(path: str | os.PathLike, cloud: PointCloud, extra: tuple[str, ...] = ("intensity",)):
    """Write a KITTI-style float32 ``.bin`` (x y z + ``extra`` fields), atomically."""
    from lidarcam.io import atomic_path

    data = cloud.as_array(extra).astype("<f4")
    path = Path(path)
    with atomic_path(path) as tmp:
        data.tofile(tmp)
    return path


# ---------------------------------------------------------------- PLY

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _read_ply(path: Path):
    raw = path.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise DataError(f"{path}: not a PLY file (no 'ply' magic or no end_header)")
    header = raw[:end].decode("ascii", errors="replace").splitlines()
    body_start = raw.find(b"\n", end) + 1
    fmt, elements, current = None, [], None
    for line in header[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "element":
            current = (parts[1], int(parts[2]), [])
            elements.append(current)
        elif parts[0] == "property":
            if current is None:
                raise DataError(f"{path}: PLY property before any element")
            if parts[1] == "list":
                current[2].append((parts[4], None))
            else:
                if parts[1] not in _PLY_TYPES:
                    raise DataError(f"{path}: unknown PLY property type {parts[1]!r}")
                current[2].append((parts[2], _PLY_TYPES[parts[1]]))
    if not elements or elements[0][0] != "vertex":
        raise DataError(f"{path}: PLY has no leading 'vertex' element")
    _, n_vertex, props = elements[0]
    if any(dt is None for _, dt in props):
        raise DataError(f"{path}: list properties on PLY vertices are not supported")
    names = [n for n, _ in props]
    if not {"x", "y", "z"} <= set(names):
        raise DataError(f"{path}: PLY vertices have no x, y, z (properties: {names})")
    if fmt == "ascii":
        lines = raw[body_start:].decode("ascii", errors="replace").splitlines()[:n_vertex]
        try:
            table = np.array([ln.split()[: len(props)] for ln in lines], dtype=np.float64)
        except ValueError as exc:
            raise DataError(f"{path}: malformed ascii PLY vertex rows ({exc})") from exc
        if table.shape != (n_vertex, len(props)):
            raise DataError(
                f"{path}: ascii PLY has {table.shape[0]} vertex rows, header promises {n_vertex}"
            )
        cols = {n: table[:, i].astype(dt) for i, (n, dt) in enumerate(props)}
    elif fmt in ("binary_little_endian", "binary_big_endian"):
        order = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(n, order + dt) for n, dt in props])
        need = dtype.itemsize * n_vertex
        if len(raw) - body_start < need:
            raise DataError(f"{path}: binary PLY body is shorter than the header promises")
        rec = np.frombuffer(raw[body_start : body_start + need], dtype=dtype)
        cols = {n: rec[n].astype(rec[n].dtype.newbyteorder("=")) for n in names}
    else:
        raise DataError(f"{path}: unknown PLY format {fmt!r}")
    xyz = np.stack([cols.pop("x"), cols.pop("y"), cols.pop("z")], axis=1).astype(np.float64)
    return xyz, cols
