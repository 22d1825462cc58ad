"""The validation layer of every text input: decoding, sizes, numbers.

Every reader of a text file (YAML, JSON, KITTI calibration and label files, extrinsics
``.txt``, cone tables) goes through :func:`read_text`, so each of them checks the same
things before it parses anything:

- the file exists and is a regular file;
- its size is within ``limits().max_text_bytes`` (checked from ``stat``, before reading);
- it is UTF-8 (a BOM is dropped; CRLF line endings are fine): a bad byte is a
  :class:`DataError` naming the file, the byte offset, the line and the column;
- it holds no NUL byte (a binary file given as text);
- it has at most ``limits().max_text_lines`` lines.

The number helpers (:func:`finite_numbers`, :func:`read_key_values`) turn text fields into
float64 with the file, line and field in every error, and refuse NaN/inf unless asked.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lidarcam.errors import DataError
from lidarcam.limits import limits

PathLike = str | os.PathLike


def _position(data: bytes, offset: int) -> tuple[int, int]:
    """1-based (line, column) of a byte offset."""
    line_start = data.rfind(b"\n", 0, offset) + 1
    return data.count(b"\n", 0, offset) + 1, offset - line_start + 1


def decode_text(data: bytes, source: str) -> str:
    """UTF-8 bytes to text (BOM dropped), DataError naming the offset of a bad byte or NUL."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line, col = _position(data, exc.start)
        raise DataError(
            f"{source}: not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start} "
            f"(line {line}, column {col}): {exc.reason}"
        ) from None
    nul = text.find("\0")
    if nul >= 0:
        offset = len(text[:nul].encode("utf-8"))
        line, col = _position(data, offset)
        raise DataError(
            f"{source}: NUL byte at offset {offset} (line {line}, column {col}): a binary "
            "file, not text"
        )
    return text


def read_text(path: PathLike, what: str = "file") -> str:
    """The whole of a text file, checked (see the module docstring).

    Args:
        path: the file.
        what: what the file is, for the not-found message (``"label file"``).
    Raises:
        DataError: missing, a directory, too large, too many lines, not UTF-8, NUL bytes.
    """
    path = Path(path)
    lim = limits()
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise DataError(f"{path}: {what} not found") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read {what} ({exc.strerror})") from None
    if path.is_dir():
        raise DataError(f"{path}: is a directory, expected a {what}")
    if size > lim.max_text_bytes:
        raise DataError(
            f"{path}: {size} bytes, more than the limit for a text file "
            f"(max_text_bytes = {lim.max_text_bytes})"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(lim.max_text_bytes + 1)
    except OSError as exc:
        raise DataError(f"{path}: cannot read {what} ({exc.strerror})") from None
    if len(data) > lim.max_text_bytes:  # grew since stat, or a device/pipe
        raise DataError(
            f"{path}: more than the limit for a text file (max_text_bytes = {lim.max_text_bytes})"
        )
    lines = data.count(b"\n") + (0 if data.endswith(b"\n") or not data else 1)
    if lines > lim.max_text_lines:
        raise DataError(
            f"{path}: {lines} lines, more than the limit (max_text_lines = {lim.max_text_lines})"
        )
    return decode_text(data, str(path))


def finite_numbers(
    fields: list[str], source: str, what: str, allow_nonfinite: bool = False
) -> np.ndarray:
    """Text fields to a float64 array; DataError naming ``source`` and ``what`` for a field
    that is not a number or (unless ``allow_nonfinite``) is NaN/inf."""
    try:
        values = np.array([float(x) for x in fields], dtype=np.float64)
    except ValueError:
        bad = next(x for x in fields if not is_float(x))
        raise DataError(f"{source}: {what}: {bad[:40]!r} is not a number") from None
    if not allow_nonfinite and not np.isfinite(values).all():
        bad = fields[int(np.flatnonzero(~np.isfinite(values))[0])]
        raise DataError(f"{source}: {what}: {bad!r} is not a finite number")
    return values


def is_float(text: str) -> bool:
    """Whether ``float(text)`` parses (nan and inf included)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_key_values(
    path: PathLike, text_keys: tuple[str, ...] = ("calib_time",), what: str = "calibration file"
) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """A ``key: numbers`` file (KITTI calibration, ``calib_velo_to_cam.txt``).

    Lines without ``:`` are ignored; keys in ``text_keys`` keep no value. Every other value
    must be finite numbers, and a key may appear once.

    Returns:
        ({key: float64 values}, {key: 1-based line number}).
    Raises:
        DataError: ``path:line: ...`` for a non-numeric or non-finite value, a repeated key.
    """
    path = Path(path)
    text = read_text(path, what)
    values: dict[str, np.ndarray] = {}
    lines: dict[str, int] = {}
    for n, line in enumerate(text.splitlines(), 1):
        if ":" not in line:
            continue
        key, rest = line.split(":", 1)
        key = key.strip()
        if key in text_keys:
            continue
        if key in values:
            raise DataError(f"{path}:{n}: key {key!r} repeats line {lines[key]}")
        values[key] = finite_numbers(rest.split(), f"{path}:{n}", key)
        lines[key] = n
    return values, lines


def yaml_numbers(value, source: str, what: str, size: int | None = None) -> np.ndarray:
    """A YAML value that must be numbers (a number, a list, nested lists) as flat float64.

    Numeric strings count (PyYAML reads ``1e-3`` without a dot as a string); booleans,
    mappings, other strings and NaN/inf do not.

    Raises:
        DataError: ``source: what: ...`` naming what was found instead, or the wrong count.
    """
    flat: list[float] = []
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, list | tuple):
            stack.extend(reversed(item))
            continue
        if isinstance(item, bool) or not isinstance(item, int | float | str):
            raise DataError(
                f"{source}: {what}: expected numbers, found {type(item).__name__} "
                f"{str(item)[:40]!r}"
            )
        try:
            number = float(item)
        except (ValueError, OverflowError):
            raise DataError(f"{source}: {what}: {str(item)[:40]!r} is not a number") from None
        if not np.isfinite(number):
            raise DataError(f"{source}: {what}: {item!r} is not a finite number")
        flat.append(number)
    if size is not None and len(flat) != size:
        raise DataError(f"{source}: {what}: {len(flat)} numbers, expected {size}")
    return np.array(flat, dtype=np.float64)


def yaml_integer(value, source: str, what: str, low: int, high: int) -> int:
    """A YAML value that must be an integer in [low, high] (``5.0`` counts, ``5.5`` not)."""
    number = yaml_numbers(value, source, what, size=1)[0]
    if number != int(number):
        raise DataError(f"{source}: {what}: {value!r} is not an integer")
    if not low <= number <= high:
        raise DataError(f"{source}: {what}: {int(number)} outside [{low}, {high}]")
    return int(number)
