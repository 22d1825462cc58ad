"""PCD files (PCL's point-cloud format): ``ascii``, ``binary`` and ``binary_compressed``.

The header is checked whole before any data is read: FIELDS / SIZE / TYPE / COUNT of one
length, COUNT at least 1, known type/size pairs, no repeated field or header line, HEIGHT at
least 1, POINTS equal to WIDTH × HEIGHT, sizes within :func:`lidarcam.limits.limits`. Then
the data must be exactly what the header declares: ascii rows of the declared width (a row
with one value more or less is an error naming the line, never a shift of the later rows),
integer values in their type's range; binary data of the declared length; compressed data
that decompresses to exactly the declared size.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.errors import DataError
from lidarcam.filecheck import (
    check_count,
    check_file_size,
    parse_ascii_table,
    parse_count,
    read_header_lines,
    xyz_float64,
)
from lidarcam.limits import limits
from lidarcam.lzf import lzf_decompress

PCD_TYPES = {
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
PCD_DATA_KINDS = ("ascii", "binary", "binary_compressed")


@dataclass(frozen=True)
class PcdLayout:
    """What a PCD header declares.

    Attributes:
        fields: (name, dtype, count) per FIELDS entry, in file order.
        n_points: POINTS (= WIDTH × HEIGHT).
        kind: the DATA kind.
        data_line: line number of the first data line.
    """

    fields: tuple[tuple[str, np.dtype, int], ...]
    n_points: int
    kind: str
    data_line: int

    @property
    def columns(self) -> list[tuple[str, np.dtype]]:
        """One (name, dtype) per value of a point: a field of COUNT n gives name, name_1, ..."""
        return [
            (name if i == 0 else f"{name}_{i}", dt)
            for name, dt, count in self.fields
            for i in range(count)
        ]


def _is_data_line(text: str) -> bool:
    first = text.split(maxsplit=1)[:1]
    return bool(first) and first[0].upper() == "DATA"


def parse_pcd_header(path: Path, lines: list[tuple[int, str]]) -> PcdLayout:
    """Check a PCD header (``(line number, text)`` pairs up to DATA) and return its layout."""
    header: dict[str, tuple[int, list[str]]] = {}
    for number, text in lines:
        if not text or text.startswith("#"):
            continue
        key, *values = text.split()
        key = key.upper()
        if key in header:
            raise DataError(
                f"{path}: line {number}: PCD header repeats {key} (first on line {header[key][0]})"
            )
        header[key] = (number, values)

    def need(key: str) -> tuple[int, list[str]]:
        if key not in header or not header[key][1]:
            raise DataError(f"{path}: PCD header has no {key} line (or it is empty)")
        return header[key]

    line, names = need("FIELDS")
    check_count(path, len(names), "PCD FIELDS count", "max_fields")
    seen = [n for n in names if n != "_"]
    if len(set(seen)) != len(seen):
        dup = next(n for n in seen if seen.count(n) > 1)
        raise DataError(f"{path}: line {line}: PCD FIELDS names {dup!r} twice")
    sizes = [parse_count(path, f"line {need('SIZE')[0]}: PCD SIZE", s) for s in need("SIZE")[1]]
    types = need("TYPE")[1]
    if "COUNT" in header:
        count_line, count_values = header["COUNT"]
        counts = [parse_count(path, f"line {count_line}: PCD COUNT", c, 1) for c in count_values]
    else:
        counts = [1] * len(names)
    for key, values in (("SIZE", sizes), ("TYPE", types), ("COUNT", counts)):
        if len(values) != len(names):
            raise DataError(
                f"{path}: line {header[key][0]}: PCD {key} has {len(values)} entries, "
                f"FIELDS has {len(names)}"
            )
    check_count(path, sum(counts), "PCD values per point", "max_fields")
    expanded = [
        name if i == 0 else f"{name}_{i}"
        for name, count in zip(names, counts, strict=True)
        if name != "_"
        for i in range(count)
    ]
    if len(set(expanded)) != len(expanded):
        dup = next(n for n in expanded if expanded.count(n) > 1)
        raise DataError(
            f"{path}: line {line}: PCD field {dup!r} appears twice (a COUNT > 1 field names "
            "its extra values name_1, name_2, ...)"
        )
    fields = []
    for name, size, type_, count in zip(names, sizes, types, counts, strict=True):
        code = PCD_TYPES.get((type_.upper(), size))
        if code is None:
            raise DataError(
                f"{path}: PCD field {name!r}: unsupported TYPE {type_!r} with SIZE {size} "
                "(expected F 4/8, U or I 1/2/4/8)"
            )
        fields.append((name, np.dtype("<" + code), count))
    if not {"x", "y", "z"} <= set(names):
        raise DataError(f"{path}: PCD has no x, y, z fields (fields: {names})")

    def number(key: str, minimum: int) -> int | None:
        if key not in header:
            return None
        where, values = header[key]
        if len(values) != 1:
            raise DataError(f"{path}: line {where}: PCD {key} needs one value, got {len(values)}")
        return parse_count(path, f"line {where}: PCD {key}", values[0], minimum)

    width, height, points = number("WIDTH", 0), number("HEIGHT", 1), number("POINTS", 0)
    if points is None:
        if width is None or height is None:
            raise DataError(f"{path}: PCD header has neither POINTS nor WIDTH and HEIGHT")
        points = width * height
    elif width is not None and height is not None and width * height != points:
        raise DataError(
            f"{path}: PCD POINTS {points} is not WIDTH × HEIGHT = {width} × {height} "
            f"= {width * height}"
        )
    check_count(path, points, "PCD POINTS", "max_points")
    data_line, data = header["DATA"]
    if len(data) != 1 or data[0].lower() not in PCD_DATA_KINDS:
        raise DataError(
            f"{path}: line {data_line}: PCD DATA must be one of {', '.join(PCD_DATA_KINDS)}, "
            f"got {' '.join(data)[:40]!r}"
        )
    return PcdLayout(tuple(fields), points, data[0].lower(), data_line + 1)


def read_pcd(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``xyz`` (N, 3) float64 and the other fields (N,) of a PCD file; padding ``_`` dropped.

    Raises:
        DataError: naming the file and the header line or data row that is wrong.
    """
    size = check_file_size(path, "PCD file")
    with path.open("rb") as f:
        lines, header_bytes = read_header_lines(f, path, "PCD", "DATA", _is_data_line)
        layout = parse_pcd_header(path, lines)
        body_bytes = size - header_bytes
        columns = layout.columns
        n = layout.n_points
        if layout.kind == "ascii":
            arrays = parse_ascii_table(path, "PCD", f.read(), layout.data_line, columns, n)
        elif layout.kind == "binary":
            arrays = _binary(path, f, body_bytes, columns, n)
        else:
            arrays = _compressed(path, f, body_bytes, layout)
    padding = [field == "_" for field, _, count in layout.fields for _ in range(count)]
    by_name = {
        name: arr for (name, _), arr, pad in zip(columns, arrays, padding, strict=True) if not pad
    }
    xyz = xyz_float64(by_name.pop("x"), by_name.pop("y"), by_name.pop("z"))
    return xyz, by_name


def _binary(path: Path, f, body_bytes: int, columns, n: int) -> list[np.ndarray]:
    dtype = np.dtype([(f"f{i}", dt) for i, (_, dt) in enumerate(columns)])
    need = dtype.itemsize * n
    if body_bytes < need:
        raise DataError(
            f"{path}: binary PCD data has {body_bytes} bytes, the header declares {n} points "
            f"of {dtype.itemsize} bytes = {need} (file cut short?)"
        )
    if body_bytes - need >= dtype.itemsize:
        raise DataError(
            f"{path}: binary PCD data has {body_bytes} bytes, {body_bytes - need} more than the "
            f"{n} points of {dtype.itemsize} bytes the header declares (wrong POINTS?)"
        )
    rec = np.frombuffer(f.read(need), dtype=dtype)
    if rec.size != n:
        raise DataError(f"{path}: binary PCD data changed while being read")
    return [rec[f"f{i}"].copy() for i in range(len(columns))]


def _compressed(path: Path, f, body_bytes: int, layout: PcdLayout) -> list[np.ndarray]:
    n = layout.n_points
    need = sum(dt.itemsize * count for _, dt, count in layout.fields) * n
    head = f.read(8)
    if len(head) < 8:
        raise DataError(
            f"{path}: binary_compressed PCD data is {len(head)} bytes, shorter than its 8-byte "
            "size header"
        )
    compressed_size, raw_size = struct.unpack("<II", head)
    if raw_size != need:
        raise DataError(
            f"{path}: binary_compressed PCD: the header declares {n} points = {need} bytes, "
            f"the compressed block says {raw_size}"
        )
    if need > limits().max_decompressed_bytes:
        raise DataError(
            f"{path}: binary_compressed PCD expands to {need} bytes, beyond the limit "
            f"max_decompressed_bytes={limits().max_decompressed_bytes} (raise it with "
            "LIDARCAM_LIMITS or set_limits)"
        )
    if compressed_size > body_bytes - 8:
        raise DataError(
            f"{path}: binary_compressed PCD declares {compressed_size} compressed bytes, the "
            f"file holds {body_bytes - 8} (file cut short?)"
        )
    try:
        data = lzf_decompress(f.read(compressed_size), raw_size)
    except DataError as exc:
        raise DataError(f"{path}: binary_compressed PCD: {exc}") from None
    arrays, pos = [], 0
    for _, dt, count in layout.fields:  # field by field: all points' values of one field
        n_bytes = dt.itemsize * count * n
        block = np.frombuffer(data, dtype=dt, count=count * n, offset=pos).reshape(n, count)
        arrays.extend(block[:, i].copy() for i in range(count))
        pos += n_bytes
    return arrays
