"""Cone-table text: cells, separators, and what the column headers mean.

:class:`TableCells` splits a table file into a header and data lines (separator tab, comma
or semicolon, detected from the header line; trailing note lines without a separator are
set aside); the header helpers recognise the columns of the three layouts
(:func:`detect_layout`):

- **wide**: ``<Prefix> x`` / ``<Prefix> y`` / ``<Prefix> Distance`` / ``<Prefix> Error``
  groups (units such as ``(m)`` allowed), the truth group's prefix one of :data:`TRUTH_WORDS`;
- **pairs**: ``True Distance`` / ``Error (<a> - <b>)`` column pairs side by side;
- **long**: ``cone`` and ``sensor`` columns (the canonical CSV).
"""

from __future__ import annotations

import csv
import logging
import re
import unicodedata
from pathlib import Path

import numpy as np

from lidarcam.errors import DataError
from lidarcam.limits import limits

log = logging.getLogger(__name__)

SEPARATORS = {"\t": "tab", ";": "semicolon", ",": "comma"}
MISSING = {"", "-", "\u2014", "na", "n/a", "nan", "none", "null"}
FIELDS = ("x", "y", "distance", "error")
FIELD_WORDS = {
    "x": "x",
    "y": "y",
    "distance": "distance",
    "dist": "distance",
    "range": "distance",
    "error": "error",
    "err": "error",
}
NAME_HEADERS = ("cone", "cones", "name", "names", "id", "label")
TRUTH_WORDS = ("true", "truth", "actual", "ground truth", "reference", "tape")
_FIELD_WORDS_LONGEST_FIRST = sorted(FIELD_WORDS, key=len, reverse=True)
# control (Cc) and invisible format (Cf) characters, line/paragraph separators: never part of
# a header or a name (NUL, escape sequences, a BOM or a zero-width space inside a cell)
_CONTROL = re.compile(
    "[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\xad\u0600-\u0605\u061c\u06dd\u070f\u180e"
    "\u200b-\u200f\u2028-\u202e\u2060-\u2064\u2066-\u206f\ufeff\ufff9-\ufffb]"
)
_PAIR_ERROR = re.compile(r"^error\b\s*(?:\((?P<expr>[^)]*)\))?\s*$", re.IGNORECASE)
_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+$")


class TableCells:
    """The data lines of a file split into cells, with their line numbers."""

    def __init__(self, path: Path, text: str):
        self.path = path
        control = _CONTROL.search(text)
        if control:
            line = text.count("\n", 0, control.start()) + 1
            column = control.start() - text.rfind("\n", 0, control.start())
            raise DataError(
                f"{path}: line {line}, character {column}: control or invisible character "
                f"U+{ord(control.group()):04X} in the table text"
            )
        lines = text.splitlines()
        numbered = [(n, s) for n, s in enumerate(lines, 1) if s.strip()]
        if not numbered:
            raise DataError(f"{path}: empty table (no header line)")
        header_line, header_text = numbered[0]
        self.separator = detect_separator(path, header_line, header_text)
        self.header_line = header_line
        self.header = [" ".join(c.split()) for c in self._split(header_text)]
        max_columns = limits().max_columns
        if len(self.header) > max_columns:
            raise DataError(
                f"{path}: line {header_line}: {len(self.header)} columns, more than the limit "
                f"(max_columns = {max_columns})"
            )
        body = numbered[1:]
        # trailing notes: non-numeric lines without any separator after the last data line
        cut = len(body)
        while cut > 0 and self.separator not in body[cut - 1][1]:
            if is_number(body[cut - 1][1]):
                break
            cut -= 1
        self.ignored_lines = tuple(n for n, _ in body[cut:])
        if self.ignored_lines:
            log.warning(
                "%s: ignoring %d trailing note line(s) without a separator (lines %s)",
                path,
                len(self.ignored_lines),
                ", ".join(map(str, self.ignored_lines)),
            )
        self.rows: list[tuple[int, list[str]]] = []
        for n, line in body[:cut]:
            cells = [c.strip() for c in self._split(line)]
            if all(c == "" for c in cells):
                continue
            self.rows.append((n, cells))
        if not self.rows:
            raise DataError(f"{path}: empty table: a header on line {header_line} but no data rows")
        for n, cells in [(header_line, self.header), *self.rows]:
            for j, cell in enumerate(cells):
                if not cell.isprintable():  # fast path: almost every cell is printable
                    _check_visible(path, n, j, cell)

    def check_widths(self, pairs: bool = False) -> None:
        """Every data line must have the header's number of cells (trailing empty cells
        aside; in a pairs table, whole trailing pairs may be absent: unequal columns)."""
        width = len(self.header)
        for k, (n, cells) in enumerate(self.rows):
            while len(cells) > width and cells[-1] == "":
                cells.pop()  # spreadsheet exports pad lines with empty cells
            if pairs and len(cells) < width:
                filled = len(cells)
                while filled > 0 and cells[filled - 1] == "":
                    filled -= 1
                if filled % 2 == 0:
                    cells = cells + [""] * (width - len(cells))
                    self.rows[k] = (n, cells)
            if len(cells) < width:
                raise DataError(
                    f"{self.path}: line {n}: ragged row: {len(cells)} cells, the header has "
                    f"{width}; column {len(cells) + 1} ({self.header[len(cells)]!r}) is missing"
                )
            if len(cells) > width:
                raise DataError(
                    f"{self.path}: line {n}: ragged row: {len(cells)} cells, the header has "
                    f"{width}; column {width + 1} has no header"
                )

    def _split(self, line: str) -> list[str]:
        return next(csv.reader([line], delimiter=self.separator, skipinitialspace=True))

    def number(self, line: int, column: int, cell: str) -> float:
        """The cell as a float (NaN if missing); DataError naming line and column if not."""
        text = cell.strip()
        if text.lower() in MISSING:
            return float("nan")
        if self.separator == ";" and _DECIMAL_COMMA.match(text):
            text = text.replace(",", ".")
        try:
            value = float(text)
        except ValueError:
            value = None
        if value is None or not np.isfinite(value):
            raise DataError(
                f"{self.path}: line {line}, column {column + 1} ({self.header[column]!r}): "
                f"{cell!r} is not a number"
            )
        return value


def _check_visible(path: Path, line: int, column: int, cell: str) -> None:
    """DataError for a control, format (invisible) or line-separator character in a cell."""
    for ch in cell:
        if unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp") and ch != "\t":
            raise DataError(
                f"{path}: line {line}, column {column + 1}: control or invisible character "
                f"U+{ord(ch):04X} in {cell[:40]!r}"
            )


def is_number(text: str) -> bool:
    """True when ``text`` reads as a number (a decimal comma counts)."""
    try:
        float(text.strip().replace(",", "."))
    except ValueError:
        return False
    return True


def detect_separator(path: Path, line: int, header: str) -> str:
    """The first of tab, semicolon, comma found in the header line; DataError if none."""
    for sep in SEPARATORS:
        if sep in header:
            return sep
    raise DataError(
        f"{path}: line {line}, column 1: unknown separator: the header {header[:60]!r} has no "
        "tab, comma or semicolon between its columns"
    )


def field_of(header: str) -> tuple[str, str] | None:
    """(prefix, field) of a wide-table header such as ``LiDAR Distance (m)``.

    Linear in the header's length (no backtracking regular expression: a header of
    thousands of separators is read as fast as a short one).
    """
    text = _strip_unit(header.strip())
    lower = text.lower()
    for word in _FIELD_WORDS_LONGEST_FIRST:
        if lower.endswith(word):
            head = text[: len(text) - len(word)]
            if head and (head[-1].isspace() or head[-1] == "_"):
                return head.rstrip().rstrip("_ \t\r\n\f\v").strip(), FIELD_WORDS[word]
            return None
    return None


def _strip_unit(text: str) -> str:
    """``text`` without a trailing ``(m)`` / ``[m]`` unit."""
    if not text or text[-1] not in ")]":
        return text
    opening = "(" if text[-1] == ")" else "["
    start = text.rfind(opening)
    if start < 0 or text[start + 1 : -1].strip().lower() != "m":
        return text
    return text[:start].rstrip()


def is_truth(prefix: str) -> bool:
    """True when a wide-table column prefix names the tape-measured truth (``True``, ...)."""
    return prefix.lower().replace("_", " ") in TRUTH_WORDS


def pair_convention(path: Path, header: str, column: int) -> float | None:
    """+1 if the pairs error header means measured - true, -1 for true - measured."""
    m = _PAIR_ERROR.match(header)
    if not m:
        return None
    expr = (m.group("expr") or "").lower()
    if not expr:
        log.info(
            "%s: column %d %r: no sign convention, assuming measured - true", path, column, header
        )
        return 1.0
    if "abs" in expr or "|" in expr:
        raise DataError(
            f"{path}: column {column} ({header!r}): absolute errors cannot give a measured "
            "distance; a pairs table needs signed errors"
        )
    parts = [p.strip() for p in expr.split("-")]
    truth = {"true", "truth", "actual", "real"}
    if len(parts) == 2 and parts[1] in truth:
        return 1.0
    if len(parts) == 2 and parts[0] in truth:
        return -1.0
    raise DataError(
        f"{path}: column {column} ({header!r}): cannot tell the sign convention; expected "
        "e.g. 'Error (Calculated - True)'"
    )


def detect_layout(cells: TableCells) -> str:
    """``"long"`` (``cone`` and ``sensor`` columns), ``"pairs"`` (truth-distance / error
    column pairs only) or ``"wide"`` (anything else) from the header."""
    lower = [h.lower() for h in cells.header]
    if "cone" in lower and "sensor" in lower:
        return "long"
    h = cells.header
    if len(h) >= 2 and len(h) % 2 == 0:
        truth_columns = [
            (field_of(c) or ("", ""))[1] == "distance" and is_truth(field_of(c)[0]) for c in h[0::2]
        ]
        error_columns = [bool(_PAIR_ERROR.match(c)) for c in h[1::2]]
        if all(truth_columns) and all(error_columns):
            return "pairs"
    return "wide"
