"""Cone-distance tables: tape-measured truth against what each sensor reported.

Three layouts are read (separator tab, comma or semicolon, detected from the header line):

- **wide** (seed 002, appendix A): a name column, the truth ``True x`` / ``True y`` /
  ``True Distance``, then per sensor ``<Sensor> x`` / ``<Sensor> y`` / ``<Sensor> Distance`` /
  ``<Sensor> Error``. Any number of sensors, found by column prefix; the sensor name is the
  prefix as written in the header (``Zed``, ``LiDAR``). Either the truth distance or both
  truth coordinates must be present; a sensor needs a distance or both coordinates.
- **pairs** (seed 002, appendix B): ``True Distance`` / ``Error (Calculated - True)`` column
  pairs side by side, one sensor. The header names no sensor, so the sensor is named by the
  caller (``pairs_sensor``, the CLI's ``--sensor``) or else by the file stem. The measured
  distance is ``true + error`` (``true - error`` when the header says ``(True - Calculated)``).
- **long** (the canonical CSV this module also writes): one measurement per line,
  ``cone,sensor,true_x,true_y,true_distance,x,y,distance[,table_error]``; ``table_error`` is
  the source table's own error column, copied as given (absolute or signed).

Coordinates are metres in the sensor-plate frame of the table (x forward, y left assumed);
distances are metres. Empty cells (or ``-``, ``NA``, ``n/a``, ``nan``) are missing values: a
sensor with no values on a line did not see that cone. Trailing lines without any separator
(notes such as ``Code link: ...`` under appendix B) are ignored and listed. Anything else
that is not a clean table is a :class:`DataError` naming the file, line and column.
"""

from __future__ import annotations

import csv
import logging
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarcam.errors import DataError
from lidarcam.io import write_text_atomic

log = logging.getLogger(__name__)

SEPARATORS = {"\t": "tab", ";": "semicolon", ",": "comma"}
LONG_COLUMNS = ("cone", "sensor", "true_x", "true_y", "true_distance", "x", "y", "distance")
LONG_OPTIONAL = ("table_error",)
MISSING = {"", "-", "\u2014", "na", "n/a", "nan", "none", "null"}
FIELDS = ("x", "y", "distance", "error")
_FIELD_WORDS = {
    "x": "x",
    "y": "y",
    "distance": "distance",
    "dist": "distance",
    "range": "distance",
    "error": "error",
    "err": "error",
}
_NAME_HEADERS = ("cone", "cones", "name", "names", "id", "label")
_TRUTH_WORDS = ("true", "truth", "actual", "ground truth", "reference", "tape")
_UNIT = re.compile(r"\s*[\(\[]\s*m\s*[\)\]]\s*$", re.IGNORECASE)
_COLUMN = re.compile(r"^(?P<prefix>.*?)[\s_]+(?P<field>x|y|distance|dist|range|error|err)$", re.I)
_PAIR_ERROR = re.compile(r"^error\b\s*(?:\((?P<expr>[^)]*)\))?\s*$", re.IGNORECASE)
_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+$")


@dataclass(frozen=True)
class ConeRecords:
    """M measurements (one cone as reported by one sensor), in file order.

    All float arrays are float64 of shape (M,), metres, NaN where the table has no value.
    ``true_distance_m`` and ``distance_m`` are the table's distance columns as given (for a
    pairs table ``distance_m`` is ``true + error``); :func:`measured_distance_m` and
    :func:`true_distance_m` fall back to ``hypot(x, y)`` where the column is absent.

    Attributes:
        cone: (M,) cone names (``line N pair K`` for pairs tables, which have none).
        sensor: (M,) sensor names as in the header.
        row: (M,) int, the table row a measurement came from: measurements of different
            sensors on the same line share it (unique across combined tables).
        source: (M,) file path of each measurement.
        line: (M,) int, 1-based line number in that file.
        table_error_m: (M,) the table's own error column, as given (sign convention unknown).
    """

    cone: np.ndarray
    sensor: np.ndarray
    row: np.ndarray
    source: np.ndarray
    line: np.ndarray
    true_x_m: np.ndarray
    true_y_m: np.ndarray
    true_distance_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    distance_m: np.ndarray
    table_error_m: np.ndarray

    def __len__(self) -> int:
        return int(self.cone.shape[0])

    @property
    def sensors(self) -> list[str]:
        """Sensor names in order of first appearance."""
        return list(dict.fromkeys(self.sensor.tolist()))

    def select(self, mask: np.ndarray) -> ConeRecords:
        """The records where the boolean ``mask`` (M,) is true."""
        return ConeRecords(**{k: getattr(self, k)[mask] for k in _RECORD_FIELDS})


_RECORD_FIELDS = tuple(ConeRecords.__dataclass_fields__)


@dataclass(frozen=True)
class ConeTable:
    """One table file read: its records and what the reader made of the file.

    Attributes:
        path: the file.
        layout: ``"wide"`` | ``"pairs"`` | ``"long"``.
        separator: ``"tab"`` | ``"comma"`` | ``"semicolon"``.
        records: the measurements.
        error_columns: sensor name -> header of that sensor's error column (wide/pairs).
        missing: sensor name -> cone names of data lines where the sensor has no value.
        ignored_lines: 1-based numbers of trailing note lines that were skipped.
        ignored_columns: headers that name no known column (skipped, with a warning).
    """

    path: Path
    layout: str
    separator: str
    records: ConeRecords
    error_columns: dict[str, str] = field(default_factory=dict)
    missing: dict[str, list[str]] = field(default_factory=dict)
    ignored_lines: tuple[int, ...] = ()
    ignored_columns: tuple[str, ...] = ()


def true_distance_m(records: ConeRecords) -> np.ndarray:
    """(M,) truth range in metres: the truth distance column, else hypot(true x, true y)."""
    return np.where(
        np.isfinite(records.true_distance_m),
        records.true_distance_m,
        np.hypot(records.true_x_m, records.true_y_m),
    )


def measured_distance_m(records: ConeRecords) -> np.ndarray:
    """(M,) measured range in metres: the sensor's distance column, else hypot(x, y)."""
    return np.where(
        np.isfinite(records.distance_m), records.distance_m, np.hypot(records.x_m, records.y_m)
    )


# --------------------------------------------------------------------------- reading


class _Cells:
    """The data lines of a file split into cells, with their line numbers."""

    def __init__(self, path: Path, text: str):
        self.path = path
        lines = text.splitlines()
        numbered = [(n, s) for n, s in enumerate(lines, 1) if s.strip()]
        if not numbered:
            raise DataError(f"{path}: empty table (no header line)")
        header_line, header_text = numbered[0]
        self.separator = _detect_separator(path, header_line, header_text)
        self.header_line = header_line
        self.header = [" ".join(c.split()) for c in self._split(header_text)]
        body = numbered[1:]
        # trailing notes: non-numeric lines without any separator after the last data line
        cut = len(body)
        while cut > 0 and self.separator not in body[cut - 1][1]:
            if _is_number(body[cut - 1][1]):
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


def _is_number(text: str) -> bool:
    try:
        float(text.strip().replace(",", "."))
    except ValueError:
        return False
    return True


def _detect_separator(path: Path, line: int, header: str) -> str:
    for sep in SEPARATORS:
        if sep in header:
            return sep
    raise DataError(
        f"{path}: line {line}, column 1: unknown separator: the header {header[:60]!r} has no "
        "tab, comma or semicolon between its columns"
    )


def _field_of(header: str) -> tuple[str, str] | None:
    """(prefix, field) of a wide-table header such as ``LiDAR Distance (m)``."""
    text = _UNIT.sub("", header).strip()
    m = _COLUMN.match(text)
    if not m:
        return None
    return m.group("prefix").strip(), _FIELD_WORDS[m.group("field").lower()]


def _is_truth(prefix: str) -> bool:
    return prefix.lower().replace("_", " ") in _TRUTH_WORDS


def _pair_convention(path: Path, header: str, column: int) -> float | None:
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


def _layout(cells: _Cells) -> str:
    lower = [h.lower() for h in cells.header]
    if "cone" in lower and "sensor" in lower:
        return "long"
    h = cells.header
    if len(h) >= 2 and len(h) % 2 == 0:
        is_truth = [
            (_field_of(c) or ("", ""))[1] == "distance" and _is_truth(_field_of(c)[0])
            for c in h[0::2]
        ]
        is_error = [bool(_PAIR_ERROR.match(c)) for c in h[1::2]]
        if all(is_truth) and all(is_error):
            return "pairs"
    return "wide"


def read_cone_table(path: str | os.PathLike, pairs_sensor: str | None = None) -> ConeTable:
    """Read one cone table (wide, pairs or long layout, detected from the header).

    Args:
        path: the table file (UTF-8 text).
        pairs_sensor: sensor name for a pairs table (default: the file stem).

    Raises:
        DataError: unreadable file, unknown separator, ragged row, non-numeric cell, missing
            truth column, empty table, negative distance; the message names file, line, column.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError as exc:
        raise DataError(f"{path}: table file not found") from exc
    except IsADirectoryError as exc:
        raise DataError(f"{path}: is a directory, expected a table file") from exc
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    cells = _Cells(path, text)
    layout = _layout(cells)
    cells.check_widths(pairs=layout == "pairs")
    if layout == "long":
        table = _read_long(cells)
    elif layout == "pairs":
        table = _read_pairs(cells, pairs_sensor or path.stem)
    else:
        table = _read_wide(cells)
    _check_distances(path, table.records)
    log.info(
        "%s: %s table, %d measurement(s) of sensor(s) %s",
        path,
        layout,
        len(table.records),
        ", ".join(table.records.sensors),
    )
    return table


class _Builder:
    """Collects records column by column."""

    def __init__(self) -> None:
        self.values: dict[str, list] = {k: [] for k in _RECORD_FIELDS}

    def add(self, **kw) -> None:
        for k in _RECORD_FIELDS:
            self.values[k].append(kw.get(k, float("nan")))

    def build(self) -> ConeRecords:
        out = {}
        for k, v in self.values.items():
            if k in ("cone", "sensor", "source"):
                out[k] = np.array(v, dtype=object)
            elif k in ("row", "line"):
                out[k] = np.array(v, dtype=np.int64)
            else:
                out[k] = np.array(v, dtype=np.float64)
        return ConeRecords(**out)


def _read_wide(cells: _Cells) -> ConeTable:
    path, header = cells.path, cells.header
    truth: dict[str, int] = {}
    sensors: dict[str, dict[str, int]] = {}
    ignored: list[str] = []
    name_column = None
    for j, h in enumerate(header):
        parsed = _field_of(h)
        if h.lower() in _NAME_HEADERS and name_column is None:
            name_column = j
            continue
        if parsed is None or not parsed[0]:
            if j == 0:
                name_column = 0
                continue
            log.warning(
                "%s: line %d: column %d %r is not a known column, ignored",
                path,
                cells.header_line,
                j + 1,
                h,
            )
            ignored.append(h)
            continue
        prefix, fld = parsed
        target = truth if _is_truth(prefix) else sensors.setdefault(prefix, {})
        if fld in target:
            raise DataError(
                f"{path}: line {cells.header_line}, column {j + 1}: {h!r} repeats column "
                f"{target[fld] + 1} ({header[target[fld]]!r})"
            )
        if _is_truth(prefix) and fld == "error":
            raise DataError(
                f"{path}: line {cells.header_line}, column {j + 1}: {h!r}: truth has no error"
            )
        target[fld] = j
    if "distance" not in truth and not ("x" in truth and "y" in truth):
        raise DataError(
            f"{path}: line {cells.header_line}: missing truth column: expected 'True Distance' or "
            f"both 'True x' and 'True y' (header: {', '.join(header)})"
        )
    if not sensors:
        raise DataError(
            f"{path}: line {cells.header_line}: no sensor columns: expected '<Sensor> Distance' "
            f"or '<Sensor> x' and '<Sensor> y' (header: {', '.join(header)})"
        )
    for name, cols in sensors.items():
        if "distance" not in cols and not ("x" in cols and "y" in cols):
            raise DataError(
                f"{path}: line {cells.header_line}: sensor {name!r} has no '{name} Distance' "
                f"and not both '{name} x' and '{name} y' columns"
            )
    builder = _Builder()
    missing: dict[str, list[str]] = {name: [] for name in sensors}
    for row, (n, line_cells) in enumerate(cells.rows):
        cone = line_cells[name_column] if name_column is not None else ""
        cone = cone or f"line {n}"
        t = {f: cells.number(n, j, line_cells[j]) for f, j in truth.items()}
        t_d = t.get("distance", np.nan)
        t_x, t_y = t.get("x", np.nan), t.get("y", np.nan)
        if not np.isfinite(t_d) and not (np.isfinite(t_x) and np.isfinite(t_y)):
            j = truth.get("distance", truth.get("x"))
            raise DataError(
                f"{path}: line {n}, column {j + 1} ({header[j]!r}): no truth value for cone "
                f"{cone!r}"
            )
        for name, cols in sensors.items():
            v = {f: cells.number(n, j, line_cells[j]) for f, j in cols.items()}
            if not any(np.isfinite(x) for x in v.values()):
                missing[name].append(cone)
                continue
            x, y, d = v.get("x", np.nan), v.get("y", np.nan), v.get("distance", np.nan)
            if not np.isfinite(d) and not (np.isfinite(x) and np.isfinite(y)):
                j = cols.get("distance", cols.get("x", cols.get("y")))
                raise DataError(
                    f"{path}: line {n}, column {j + 1} ({header[j]!r}): sensor {name!r} has "
                    f"neither a distance nor both coordinates for cone {cone!r}"
                )
            builder.add(
                cone=cone, sensor=name, row=row, source=str(path), line=n,
                true_x_m=t_x, true_y_m=t_y, true_distance_m=t_d,
                x_m=x, y_m=y, distance_m=d, table_error_m=v.get("error", np.nan),
            )  # fmt: skip
    errors = {name: header[cols["error"]] for name, cols in sensors.items() if "error" in cols}
    return ConeTable(
        path=path,
        layout="wide",
        separator=SEPARATORS[cells.separator],
        records=builder.build(),
        error_columns=errors,
        missing={k: v for k, v in missing.items() if v},
        ignored_lines=cells.ignored_lines,
        ignored_columns=tuple(ignored),
    )


def _read_pairs(cells: _Cells, sensor: str) -> ConeTable:
    path, header = cells.path, cells.header
    signs = [_pair_convention(path, header[j], j + 1) for j in range(1, len(header), 2)]
    builder = _Builder()
    row = 0
    for n, line_cells in cells.rows:
        for k, sign in enumerate(signs):
            j = 2 * k
            t_d = cells.number(n, j, line_cells[j])
            err = cells.number(n, j + 1, line_cells[j + 1])
            if not np.isfinite(t_d) and not np.isfinite(err):
                continue  # side-by-side columns of unequal length
            if not np.isfinite(t_d) or not np.isfinite(err):
                bad = j if not np.isfinite(t_d) else j + 1
                raise DataError(
                    f"{path}: line {n}, column {bad + 1} ({header[bad]!r}): empty, but its pair "
                    "column has a value"
                )
            builder.add(
                cone=f"line {n} pair {k + 1}", sensor=sensor, row=row, source=str(path), line=n,
                true_distance_m=t_d, distance_m=t_d + sign * err, table_error_m=err,
            )  # fmt: skip
            row += 1
    return ConeTable(
        path=path,
        layout="pairs",
        separator=SEPARATORS[cells.separator],
        records=builder.build(),
        error_columns={sensor: header[1]},
        ignored_lines=cells.ignored_lines,
    )


def _read_long(cells: _Cells) -> ConeTable:
    path, header = cells.path, cells.header
    index: dict[str, int] = {}
    ignored = []
    for j, h in enumerate(header):
        key = h.lower().replace(" ", "_")
        if key in LONG_COLUMNS + LONG_OPTIONAL and key not in index:
            index[key] = j
        else:
            log.warning("%s: column %d %r is not a canonical column, ignored", path, j + 1, h)
            ignored.append(h)
    if "true_distance" not in index and not ("true_x" in index and "true_y" in index):
        raise DataError(
            f"{path}: line {cells.header_line}: missing truth column: expected 'true_distance' "
            f"or both 'true_x' and 'true_y' (header: {', '.join(header)})"
        )
    if "distance" not in index and not ("x" in index and "y" in index):
        raise DataError(
            f"{path}: line {cells.header_line}: missing measurement column: expected 'distance' "
            f"or both 'x' and 'y' (header: {', '.join(header)})"
        )
    builder = _Builder()
    seen: dict[tuple[str, str], int] = {}
    rows: dict[tuple[str, int], int] = {}
    for n, line_cells in cells.rows:
        cone, sensor = line_cells[index["cone"]], line_cells[index["sensor"]]
        for key in ("cone", "sensor"):
            if not line_cells[index[key]]:
                raise DataError(f"{path}: line {n}, column {index[key] + 1} ({key!r}): empty")
        v = {
            k: cells.number(n, j, line_cells[j])
            for k, j in index.items()
            if k not in ("cone", "sensor")
        }
        if not np.isfinite(v.get("true_distance", np.nan)) and not (
            np.isfinite(v.get("true_x", np.nan)) and np.isfinite(v.get("true_y", np.nan))
        ):
            j = index.get("true_distance", index.get("true_x"))
            raise DataError(f"{path}: line {n}, column {j + 1} ({header[j]!r}): no truth value")
        if not np.isfinite(v.get("distance", np.nan)) and not (
            np.isfinite(v.get("x", np.nan)) and np.isfinite(v.get("y", np.nan))
        ):
            j = index.get("distance", index.get("x"))
            raise DataError(
                f"{path}: line {n}, column {j + 1} ({header[j]!r}): neither a distance nor both "
                "coordinates"
            )
        # the k-th line of a (cone, sensor) pair belongs to the k-th row of that cone
        k = seen.get((cone, sensor), 0)
        seen[(cone, sensor)] = k + 1
        row = rows.setdefault((cone, k), len(rows))
        builder.add(
            cone=cone, sensor=sensor, row=row, source=str(path), line=n,
            true_x_m=v.get("true_x", np.nan), true_y_m=v.get("true_y", np.nan),
            true_distance_m=v.get("true_distance", np.nan), x_m=v.get("x", np.nan),
            y_m=v.get("y", np.nan), distance_m=v.get("distance", np.nan),
            table_error_m=v.get("table_error", np.nan),
        )  # fmt: skip
    return ConeTable(
        path=path,
        layout="long",
        separator=SEPARATORS[cells.separator],
        records=builder.build(),
        ignored_lines=cells.ignored_lines,
        ignored_columns=tuple(ignored),
    )


def _check_distances(path: Path, records: ConeRecords) -> None:
    for name in ("true_distance_m", "distance_m"):
        bad = np.flatnonzero(getattr(records, name) < 0)
        if bad.size:
            i = bad[0]
            raise DataError(
                f"{path}: line {records.line[i]}: negative {name[:-2].replace('_', ' ')} "
                f"{getattr(records, name)[i]:g} m for cone {records.cone[i]!r} "
                f"({records.sensor[i]})"
            )


def read_cone_tables(
    paths: Sequence[str | os.PathLike],
    pairs_sensor: str | None = None,
    per_table: bool = False,
) -> tuple[list[ConeTable], ConeRecords]:
    """Read several tables and combine their records.

    Sensors of different tables are merged by name; with ``per_table`` each sensor is
    renamed ``<sensor> (<file stem>)`` so the tables stay apart. When more than one table is
    given, cone names are qualified as ``<file stem>/<cone>``.

    Returns:
        the tables as read, and the combined records.
    """
    if not paths:
        raise DataError("no cone table given")
    tables = [read_cone_table(p, pairs_sensor) for p in paths]
    parts = []
    offset = 0
    for table in tables:
        r = table.records
        cone, sensor = r.cone, r.sensor
        if len(tables) > 1:
            cone = np.array([f"{table.path.stem}/{c}" for c in cone], dtype=object)
        if per_table:
            sensor = np.array([f"{s} ({table.path.stem})" for s in sensor], dtype=object)
        parts.append(
            ConeRecords(**{
                **{k: getattr(r, k) for k in _RECORD_FIELDS},
                "cone": cone, "sensor": sensor, "row": r.row + offset,
            })
        )  # fmt: skip
        offset += int(r.row.max()) + 1 if len(r) else 0
    combined = ConeRecords(
        **{k: np.concatenate([getattr(p, k) for p in parts]) for k in _RECORD_FIELDS}
    )
    return tables, combined


# --------------------------------------------------------------------------- export


def _fmt(value: float) -> str:
    return "" if not np.isfinite(value) else format(float(value), ".10g")


def long_csv_text(records: ConeRecords) -> str:
    """The records as canonical long CSV text (header + one line per measurement)."""
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(LONG_COLUMNS + LONG_OPTIONAL)
    for i in range(len(records)):
        writer.writerow([
            records.cone[i], records.sensor[i],
            *(_fmt(getattr(records, k)[i]) for k in (
                "true_x_m", "true_y_m", "true_distance_m", "x_m", "y_m", "distance_m",
                "table_error_m",
            )),
        ])  # fmt: skip
    return buf.getvalue()


def write_long_csv(path: str | os.PathLike, records: ConeRecords) -> Path:
    """Write the records as canonical long CSV, atomically. Returns the path."""
    return write_text_atomic(path, long_csv_text(records))
