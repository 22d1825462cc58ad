"""PLY files (ascii, binary little/big endian): the leading ``vertex`` element as a cloud.

The header is checked whole before any data is read (``format`` and ``element`` lines with
their values, every ``property`` line complete with a known type, no repeated property);
the vertex data must be exactly what the header declares (ascii rows of the declared width,
integer values in their type's range; binary data long enough).
"""

from __future__ import annotations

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

PLY_TYPES = {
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
PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")


def _parse_header(path: Path, lines: list[tuple[int, str]]):
    """(format, vertex count, [(name, dtype code)], first data line) of a PLY header."""
    fmt, elements, current = None, [], None
    for number, text in lines[1:-1]:
        parts = text.split()
        where = f"{path}: line {number}"
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format":
            if fmt is not None:
                raise DataError(f"{where}: PLY header repeats its format line")
            if len(parts) != 3 or parts[1] not in PLY_FORMATS:
                raise DataError(
                    f"{where}: expected 'format {{{'|'.join(PLY_FORMATS)}}} 1.0', got {text[:60]!r}"
                )
            fmt = parts[1]
        elif parts[0] == "element":
            if len(parts) != 3:
                raise DataError(f"{where}: expected 'element NAME COUNT', got {text[:60]!r}")
            current = (parts[1], parse_count(path, f"line {number}: PLY element", parts[2]), [])
            elements.append(current)
        elif parts[0] == "property":
            if current is None:
                raise DataError(f"{where}: PLY property before any element")
            if len(parts) >= 2 and parts[1] == "list":
                if len(parts) != 5:
                    raise DataError(
                        f"{where}: expected 'property list COUNT_TYPE ITEM_TYPE NAME', "
                        f"got {text[:60]!r}"
                    )
                current[2].append((parts[4], None))
                continue
            if len(parts) != 3:
                raise DataError(f"{where}: expected 'property TYPE NAME', got {text[:60]!r}")
            if parts[1] not in PLY_TYPES:
                raise DataError(f"{where}: unknown PLY property type {parts[1]!r}")
            if any(name == parts[2] for name, _ in current[2]):
                raise DataError(f"{where}: PLY property {parts[2]!r} repeats")
            current[2].append((parts[2], PLY_TYPES[parts[1]]))
        else:
            raise DataError(f"{where}: unknown PLY header line {text[:60]!r}")
    if fmt is None:
        raise DataError(f"{path}: PLY header has no format line")
    if not elements or elements[0][0] != "vertex":
        raise DataError(f"{path}: PLY has no leading 'vertex' element")
    _, n_vertex, props = elements[0]
    if any(dt is None for _, dt in props):
        raise DataError(f"{path}: list properties on PLY vertices are not supported")
    names = [n for n, _ in props]
    if not {"x", "y", "z"} <= set(names):
        raise DataError(f"{path}: PLY vertices have no x, y, z (properties: {names})")
    check_count(path, len(props), "PLY vertex properties", "max_fields")
    check_count(path, n_vertex, "PLY vertex count", "max_points")
    return fmt, n_vertex, props, len(lines) + 1


def read_ply(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``xyz`` (N, 3) float64 and the other vertex properties (N,) of a PLY file.

    Raises:
        DataError: naming the file and the header line or data row that is wrong.
    """
    size = check_file_size(path, "PLY file")
    with path.open("rb") as f:
        if f.read(4).rstrip(b"\r\n") != b"ply":
            raise DataError(f"{path}: not a PLY file (no 'ply' magic line)")
        f.seek(0)
        lines, header_bytes = read_header_lines(
            f, path, "PLY", "end_header", lambda t: t == "end_header"
        )
        fmt, n_vertex, props, first_line = _parse_header(path, lines)
        if fmt == "ascii":
            columns = [(n, np.dtype(dt)) for n, dt in props]
            arrays = parse_ascii_table(
                path, "PLY", f.read(), first_line, columns, n_vertex, stop_after=True
            )
            cols = dict(zip([n for n, _ in props], arrays, strict=True))
        else:
            order = "<" if fmt == "binary_little_endian" else ">"
            dtype = np.dtype([(n, order + dt) for n, dt in props])
            need = dtype.itemsize * n_vertex
            if size - header_bytes < need:
                raise DataError(
                    f"{path}: binary PLY data has {size - header_bytes} bytes, the header "
                    f"declares {n_vertex} vertices of {dtype.itemsize} bytes = {need} "
                    "(file cut short?)"
                )
            rec = np.frombuffer(f.read(need), dtype=dtype)
            if rec.size != n_vertex:
                raise DataError(f"{path}: binary PLY data changed while being read")
            cols = {n: rec[n].astype(rec[n].dtype.newbyteorder("=")) for n, _ in props}
    xyz = xyz_float64(cols.pop("x"), cols.pop("y"), cols.pop("z"))
    return xyz, cols
