"""Point-cloud files: PCD (ascii, binary, binary_compressed), PLY, KITTI ``.bin``, ``.npy``.

Every reader returns a :class:`PointCloud`: ``xyz`` (N, 3) float64 metres in the sensor's
frame, plus every other per-point field of the file (intensity, ring, time, ...) by name.
The formats' readers are :mod:`lidarcam.pcd`, :mod:`lidarcam.ply` and (here) ``.bin`` /
``.npy``; each checks sizes against :func:`lidarcam.limits.limits` before it reads or
allocates and raises :class:`~lidarcam.errors.DataError` naming the file for any bad input.
"""

from __future__ import annotations

import logging
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarcam.errors import ConfigError, DataError
from lidarcam.filecheck import check_count, check_file_size, xyz_float64
from lidarcam.limits import limits
from lidarcam.lzf import lzf_compress_literal, lzf_decompress
from lidarcam.pcd import read_pcd
from lidarcam.ply import read_ply

__all__ = [
    "CLOUD_SUFFIXES",
    "PointCloud",
    "correct_ring_ranges",
    "lzf_compress_literal",
    "lzf_decompress",
    "read_cloud",
    "write_bin",
    "write_pcd",
]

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
    ``lidar_ring_corrections``; see :func:`lidarcam.io.read_ring_corrections`).

    Raises:
        DataError: no ring field, a ring index below 0 or above ``limits().max_ring``, a
            non-finite correction.
    """
    name = cloud.source or "cloud"
    if "ring" not in cloud.fields:
        raise DataError(f"{name}: no ring field: ring corrections need one")
    ring = np.asarray(cloud.fields["ring"])
    if ring.size and (
        not np.all(np.isfinite(ring)) or ring.min() < 0 or ring.max() > limits().max_ring
    ):
        raise DataError(
            f"{name}: ring field holds {ring.min():.12g}..{ring.max():.12g}, expected indices 0.."
            f"{limits().max_ring} (limit max_ring)"
        )
    ring = ring.astype(np.int64)
    table = np.zeros(int(ring.max(initial=0)) + 1)
    for k, v in corrections.items():
        if not np.isfinite(v):
            raise DataError(f"{name}: ring {k} has a non-finite range correction {v!r}")
        if 0 <= k < table.size:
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
        xyz, fields = read_pcd(path)
    elif suffix == ".ply":
        xyz, fields = read_ply(path)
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
    if not np.any(xyz):
        raise DataError(
            f"{path}: all {xyz.shape[0]} points are at the origin (0, 0, 0): a zero-filled "
            "or sparse file, not a sweep"
        )
    return PointCloud(np.ascontiguousarray(xyz, dtype=np.float64), fields, str(path))


# ---------------------------------------------------------------- KITTI .bin / .npy


def _read_bin(path: Path, columns: int, names: tuple[str, ...] | None):
    if not isinstance(columns, int | np.integer) or isinstance(columns, bool) or columns < 3:
        raise ConfigError(f"{path}: bin_columns must be an integer >= 3 (x y z), got {columns!r}")
    if columns > limits().max_fields:
        raise ConfigError(
            f"{path}: bin_columns {columns} exceeds the limit max_fields={limits().max_fields}"
        )
    default = ("intensity", "time") + tuple(f"c{i}" for i in range(5, columns + 1))
    names = tuple(names) if names is not None else default[: columns - 3]
    if len(names) != columns - 3:
        raise ConfigError(
            f"{path}: bin_fields needs {columns - 3} names (bin_columns {columns} minus x y z), "
            f"got {len(names)}"
        )
    if len(set(names)) != len(names) or {"x", "y", "z"} & set(names):
        raise ConfigError(f"{path}: bin_fields must be distinct names other than x, y, z")
    size = check_file_size(path, ".bin cloud")
    record = 4 * columns
    if size % record:
        raise DataError(
            f"{path}: size {size} bytes is not a multiple of {record} "
            f"({columns} float32 values per point)"
        )
    n = check_count(path, size // record, ".bin points", "max_points")
    data = np.fromfile(path, dtype="<f4", count=n * columns)
    if data.size != n * columns:
        raise DataError(f"{path}: .bin file changed while being read")
    data = data.reshape(n, columns)
    fields = {name: data[:, 3 + i].copy() for i, name in enumerate(names)}
    return xyz_float64(data[:, 0], data[:, 1], data[:, 2]), fields


def _npy_header(path: Path, f) -> tuple[tuple[int, ...], bool, np.dtype]:
    magic = f.read(6)
    if not magic:
        raise DataError(f"{path}: empty file, not a .npy array")
    if magic.startswith(b"PK"):
        raise DataError(f"{path}: a .npz (zip) archive, not a .npy array: save one array")
    if magic != b"\x93NUMPY":
        raise DataError(f"{path}: not a .npy file (no \\x93NUMPY magic)")
    f.seek(0)
    try:
        version = np.lib.format.read_magic(f)
        reader = (
            np.lib.format.read_array_header_1_0
            if version == (1, 0)
            else np.lib.format.read_array_header_2_0
        )
        shape, fortran, dtype = reader(f, max_header_size=limits().max_header_bytes)
    except Exception as exc:  # noqa: BLE001 - numpy's header parser raises many kinds
        reason = (str(exc).strip().splitlines() or [""])[0][:120]
        raise DataError(f"{path}: corrupt .npy header ({type(exc).__name__}: {reason})") from None
    return tuple(int(d) for d in shape), bool(fortran), dtype


def _npy_columns(path: Path, dtype: np.dtype) -> list[tuple[str, str, int | None]]:
    """(field name, numpy field, index in a sub-array or None) of a structured dtype."""
    out = []
    for name in dtype.names:
        sub = dtype.fields[name][0]
        base, shape = sub.base, sub.shape
        if base.kind not in ("iuf" if name in ("x", "y", "z") else "biuf") or base.names:
            raise DataError(f"{path}: field {name!r} has type {sub}, expected numbers")
        if name in ("x", "y", "z") and shape:
            raise DataError(f"{path}: field {name!r} has shape {shape}, expected one value")
        count = int(np.prod(shape)) if shape else 0
        if count == 0 and shape:
            continue
        out += (
            [(name, name, None)]
            if not shape
            else [(name if i == 0 else f"{name}_{i}", name, i) for i in range(count)]
        )
    return out


def _read_npy(path: Path):
    size = check_file_size(path, ".npy file")
    with path.open("rb") as f:
        shape, fortran, dtype = _npy_header(path, f)
        if dtype.hasobject:
            raise DataError(f"{path}: .npy of Python objects, expected numbers")
        if dtype.names:
            if not {"x", "y", "z"} <= set(dtype.names):
                raise DataError(f"{path}: structured array without x, y, z fields: {dtype.names}")
            if len(shape) != 1:
                raise DataError(f"{path}: structured array of shape {shape}, expected (N,)")
            columns = _npy_columns(path, dtype)
            check_count(path, len(columns), ".npy fields", "max_fields")
        else:
            if dtype.kind not in "iuf":
                raise DataError(f"{path}: .npy of {dtype}, expected numbers (int or float)")
            if len(shape) != 2 or shape[1] < 3:
                raise DataError(f"{path}: expected an (N, >=3) array, got shape {shape}")
            check_count(path, shape[1], ".npy columns", "max_fields")
        n = check_count(path, shape[0], ".npy points", "max_points")
        count = int(np.prod(shape, dtype=np.int64))
        need = count * dtype.itemsize
        if size - f.tell() < need:
            raise DataError(
                f"{path}: .npy data has {size - f.tell()} bytes, its header declares {shape} "
                f"of {dtype} = {need} (file cut short?)"
            )
        flat = np.fromfile(f, dtype=dtype, count=count)
    if flat.size != count:
        raise DataError(f"{path}: .npy file changed while being read")
    data = flat.reshape(shape[::-1]).T if fortran else flat.reshape(shape)
    if dtype.names:
        xyz = xyz_float64(data["x"], data["y"], data["z"])
        fields = {
            out: np.array(data[name] if i is None else data[name].reshape(n, -1)[:, i])
            for out, name, i in columns
            if name not in ("x", "y", "z")
        }
        return xyz, fields
    fields = {
        ("intensity" if i == 3 else f"c{i + 1}"): data[:, i].copy() for i in range(3, data.shape[1])
    }
    return xyz_float64(data[:, 0], data[:, 1], data[:, 2]), fields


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
