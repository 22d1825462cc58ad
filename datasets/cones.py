"""Cone-distance tables: tape-measured truth against what each sensor reported.

Three layouts are read (separator tab, comma or semicolon, detected from the header line):

- **wide**: a name column, the truth ``True x`` / ``True y`` / ``True Distance``, then per
  sensor ``<Sensor> x`` / ``<Sensor> y`` / ``<Sensor> Distance`` / ``<Sensor> Error``. Any
  number of sensors, found by column prefix; the sensor name is the prefix as written in the
  header (``Zed``, ``LiDAR``). Either the truth distance or both truth coordinates must be
  present; a sensor needs a distance or both coordinates.
- **pairs**: ``True Distance`` / ``Error (Calculated - True)`` column pairs side by side
  (columns of unequal length allowed), one sensor. The header names no sensor, so the
  sensor is named by the caller (the ``pairs_sensor`` setting) or else by the file stem. The
  measured distance is ``true + error`` (``true - error`` when the header says
  ``(True - Calculated)``).
- **long** (the canonical CSV that :func:`write_long_csv` writes): one measurement per line,
  ``cone,sensor,true_x,true_y,true_distance,x,y,distance[,table_error]``; ``table_error`` is
  the source table's own error column, copied as given (absolute or signed).

Coordinates are metres in the sensor-plate frame of the table (x forward, y left assumed);
distances are metres. Empty cells (or ``-``, ``NA``, ``n/a``, ``nan``) are missing values: a
sensor with no values on a line did not see that cone. Trailing lines without any separator
(notes such as ``Code link: ...`` under the table) are ignored and listed. Anything else
that is not a clean table is a :class:`DataError` naming the file, line and column.

The record types and the long-CSV writer live in :mod:`lidarcam.datasets.cone_records`, the
cell and header parsing in :mod:`lidarcam.datasets.cone_columns`; both are re-exported here.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidarcam.datasets.cone_columns import (
    NAME_HEADERS,
    SEPARATORS,
    TableCells,
    detect_layout,
    field_of,
    is_truth,
    pair_convention,
)
from lidarcam.datasets.cone_records import (
    LONG_COLUMNS,
    LONG_OPTIONAL,
    RECORD_FIELDS,
    ConeRecords,
    ConeTable,
    RecordBuilder,
    long_csv_text,
    measured_distance_m,
    true_distance_m,
    write_long_csv,
)
from lidarcam.errors import DataError
from lidarcam.text_io import read_text

__all__ = [
    "LONG_COLUMNS",
    "LONG_OPTIONAL",
    "ConeRecords",
    "ConeTable",
    "long_csv_text",
    "measured_distance_m",
    "read_cone_table",
    "read_cone_tables",
    "true_distance_m",
    "write_long_csv",
]

log = logging.getLogger(__name__)


def read_cone_table(path: str | os.PathLike, pairs_sensor: str | None = None) -> ConeTable:
    """Read one cone table (wide, pairs or long layout, detected from the header).

    Args:
        path: the table file (UTF-8 text).
        pairs_sensor: sensor name for a pairs table (default: the file stem).

    Raises:
        DataError: unreadable file (missing, not UTF-8, over ``max_text_bytes`` /
            ``max_text_lines``), a control character, more than ``max_columns`` columns,
            unknown separator, ragged row, non-numeric cell, missing truth column, empty
            table, negative distance; the message names file, line, column.
    """
    path = Path(path)
    cells = TableCells(path, read_text(path, "table file"))
    layout = detect_layout(cells)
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


def _read_wide(cells: TableCells) -> ConeTable:
    path, header = cells.path, cells.header
    truth: dict[str, int] = {}
    sensors: dict[str, dict[str, int]] = {}
    ignored: list[str] = []
    name_column = None
    for j, h in enumerate(header):
        parsed = field_of(h)
        if h.lower() in NAME_HEADERS and name_column is None:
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
        target = truth if is_truth(prefix) else sensors.setdefault(prefix, {})
        if fld in target:
            raise DataError(
                f"{path}: line {cells.header_line}, column {j + 1}: {h!r} repeats column "
                f"{target[fld] + 1} ({header[target[fld]]!r})"
            )
        if is_truth(prefix) and fld == "error":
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
    builder = RecordBuilder()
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


def _read_pairs(cells: TableCells, sensor: str) -> ConeTable:
    path, header = cells.path, cells.header
    signs = [pair_convention(path, header[j], j + 1) for j in range(1, len(header), 2)]
    builder = RecordBuilder()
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


def _read_long(cells: TableCells) -> ConeTable:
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
    builder = RecordBuilder()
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
                **{k: getattr(r, k) for k in RECORD_FIELDS},
                "cone": cone, "sensor": sensor, "row": r.row + offset,
            })
        )  # fmt: skip
        offset += int(r.row.max()) + 1 if len(r) else 0
    combined = ConeRecords(
        **{k: np.concatenate([getattr(p, k) for p in parts]) for k in RECORD_FIELDS}
    )
    return tables, combined
