"""Checks shared by the binary readers (clouds, images): sizes against
:func:`lidarcam.limits.limits` before reading, a bounded UTF-8 header reader, and the
ascii-table parser of PCD and PLY (every row the same width, values in their type's range).

Every check raises :class:`~lidarcam.errors.DataError` naming the file (and the line or
header field), never another exception.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np

from lidarcam.errors import DataError
from lidarcam.limits import limits

# lines of an ascii table parsed at once (bounds the temporary Python strings)
_CHUNK_LINES = 1 << 16


def check_file_size(path: Path, what: str) -> int:
    """The size of ``path`` in bytes, refused above ``limits().max_file_bytes``."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DataError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if size > limits().max_file_bytes:
        raise DataError(
            f"{path}: {what} of {size} bytes exceeds the limit max_file_bytes="
            f"{limits().max_file_bytes} (raise it with LIDARCAM_LIMITS or set_limits)"
        )
    return size


def check_count(path: Path, count: int, what: str, limit_name: str) -> int:
    """``count`` (a number of points, fields, pixels) refused above the named limit."""
    limit = getattr(limits(), limit_name)
    if count > limit:
        raise DataError(
            f"{path}: {what} {count} exceeds the limit {limit_name}={limit} "
            "(raise it with LIDARCAM_LIMITS or set_limits)"
        )
    return count


def parse_count(path: Path, where: str, token: str, minimum: int = 0) -> int:
    """A non-negative integer header value (``POINTS``, ``element vertex N``)."""
    try:
        value = int(token)
    except ValueError:
        raise DataError(f"{path}: {where}: expected an integer, got {token[:40]!r}") from None
    if value < minimum:
        raise DataError(f"{path}: {where}: must be at least {minimum}, got {value}")
    return value


def read_header_lines(
    f: BinaryIO, path: Path, kind: str, last: str, is_last
) -> tuple[list[tuple[int, str]], int]:
    """The header lines of a binary file up to its ``last`` line (``is_last(line)`` true).

    Returns ``([(line number, stripped text), ...], header size in bytes)``. The header is
    read line by line up to ``limits().max_header_bytes``; it must be UTF-8.
    """
    lines: list[tuple[int, str]] = []
    budget = limits().max_header_bytes
    used = 0
    while True:
        raw = f.readline(budget - used + 1)
        used += len(raw)
        if not raw or not raw.endswith(b"\n"):
            if used > budget:
                raise DataError(
                    f"{path}: {kind} header longer than the limit max_header_bytes={budget}"
                )
            final = lines[-1][1] if lines else ""
            raise DataError(
                f"{path}: {kind} header has no {last} line (file cut short or not a {kind} "
                f"file; last line read: {final[:40]!r})"
            )
        number = len(lines) + 1
        try:
            text = raw.decode("utf-8").strip()
        except UnicodeDecodeError as exc:
            raise DataError(
                f"{path}: line {number}: {kind} header is not UTF-8 text "
                f"(byte {raw[exc.start]:#04x} at column {exc.start + 1})"
            ) from None
        if "\0" in text:
            raise DataError(f"{path}: line {number}: {kind} header holds a NUL byte")
        lines.append((number, text))
        if is_last(text):
            return lines, used


def xyz_float64(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(N, 3) float64 of three coordinate columns (a signalling NaN read from a file becomes
    a plain NaN without a warning; the reader's ``nonfinite`` setting handles it)."""
    with np.errstate(invalid="ignore"):
        return np.stack([np.asarray(c).astype(np.float64) for c in (x, y, z)], axis=1)


def _values_per_line(raw: bytes, n_lines: int) -> np.ndarray:
    """How many whitespace-separated values each line of ASCII ``raw`` holds (the
    whitespace of ``str.split``: space, \\t-\\r, \\x1c-\\x1f)."""
    arr = np.frombuffer(raw, dtype=np.uint8)
    space = (arr == 32) | ((arr >= 9) & (arr <= 13)) | ((arr >= 28) & (arr <= 31))
    first = ~space
    first[1:] &= space[:-1]
    line = np.searchsorted(np.flatnonzero(arr == 10), np.flatnonzero(first))
    return np.bincount(line, minlength=n_lines)


_FLOAT_MAX = {4: float(np.finfo(np.float32).max), 8: float(np.finfo(np.float64).max)}


def parse_ascii_table(
    path: Path,
    kind: str,
    body: bytes,
    first_line: int,
    columns: Sequence[tuple[str, np.dtype]],
    n_rows: int,
    stop_after: bool = False,
) -> list[np.ndarray]:
    """The columns of a whitespace-separated table of ``n_rows`` rows (blank lines skipped).

    Every row must hold exactly ``len(columns)`` values, integer columns integral values
    within their type's range, float32 columns values within float32's (NaN/inf allowed);
    errors name the line (``first_line`` is the number of the body's first line). With
    ``stop_after`` the lines after the last row are left alone (a PLY's other elements);
    otherwise a row beyond ``n_rows`` is an error.
    """
    n_cols = len(columns)
    table = np.empty((n_rows, n_cols), dtype=np.float64)
    # 64-bit integers beyond 2**53 lose digits through float64: keep their text
    wide = {i: [] for i, (_, dt) in enumerate(columns) if dt.kind in "iu" and dt.itemsize == 8}
    row = 0
    lines = body.split(b"\n")
    for start in range(0, len(lines), _CHUNK_LINES):
        if row == n_rows and stop_after:
            break
        chunk = lines[start : start + _CHUNK_LINES]
        raw = b"\n".join(chunk)
        try:
            text = raw.decode("ascii")
        except UnicodeDecodeError:
            bad = next(i for i, ln in enumerate(chunk) if not ln.isascii())
            raise DataError(
                f"{path}: line {first_line + start + bad}: non-ASCII byte in the {kind} data"
            ) from None
        counts = _values_per_line(raw, len(chunk))
        numbers = np.flatnonzero(counts)  # the rows: lines that are not blank
        if stop_after:
            numbers = numbers[: n_rows - row]
        if row + numbers.size > n_rows:
            raise DataError(
                f"{path}: line {first_line + start + int(numbers[n_rows - row])}: more data "
                f"rows than the {n_rows} the {kind} header declares"
            )
        wrong = numbers[counts[numbers] != n_cols]
        if wrong.size:
            raise DataError(
                f"{path}: line {first_line + start + int(wrong[0])}: {int(counts[wrong[0]])} "
                f"values, the {kind} header declares {n_cols} per row"
            )
        k = numbers.size
        tokens = text.split()[: k * n_cols]  # every row before has exactly n_cols values
        try:
            values = np.array(tokens, dtype=np.float64)
        except ValueError:
            lines_text = text.split("\n")
            for n in numbers.tolist():
                for value in lines_text[n].split():
                    try:
                        float(value)
                    except ValueError:
                        raise DataError(
                            f"{path}: line {first_line + start + n}: {value[:40]!r} is not a number"
                        ) from None
            raise  # pragma: no cover - np.array and float() agree on what is a number
        table[row : row + k] = values.reshape(k, n_cols)
        for i, kept in wide.items():
            kept.extend(tokens[i::n_cols])
        row += k
    if row != n_rows:
        raise DataError(
            f"{path}: {kind} data has {row} rows, the header declares {n_rows} (file cut short?)"
        )
    return [
        _checked_column(path, kind, name, table[:, i], dt, wide.get(i))
        for i, (name, dt) in enumerate(columns)
    ]


def _checked_column(path: Path, kind: str, name: str, values: np.ndarray, dt: np.dtype, text):
    if dt.kind in "iu":
        info = np.iinfo(dt)
        low, high = float(info.min), float(info.max) + 1.0  # both exact in float64
        finite = np.isfinite(values)
        bad = ~finite | (values != np.round(values)) | (values < low) | (values >= high)
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(
                f"{path}: {kind} field {name!r} ({dt.name}): value {values[i]:.12g} of row "
                f"{i + 1} is not an integer in [{info.min}, {info.max}]"
            )
        if text is not None and np.any(np.abs(values) > 2.0**53):
            try:
                return np.array(text, dtype=dt)
            except (ValueError, OverflowError):
                pass  # written as floats ("1e18"): their float64 value is all there is
        return values.astype(dt)
    if dt.kind == "f" and dt.itemsize < 8:
        big = np.isfinite(values) & (np.abs(values) > _FLOAT_MAX[4])
        if big.any():
            i = int(np.argmax(big))
            raise DataError(
                f"{path}: {kind} field {name!r} (float32): value {values[i]:.12g} of row "
                f"{i + 1} is beyond float32's range"
            )
    return values.astype(dt)
