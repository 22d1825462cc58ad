"""Cone-distance records: tape-measured truth against what each sensor reported.

:class:`ConeRecords` holds M measurements (one cone as reported by one sensor) as parallel
arrays; :class:`ConeTable` one table file as read (:mod:`lidarcam.datasets.cones`). The
canonical *long* CSV (one measurement per line,
``cone,sensor,true_x,true_y,true_distance,x,y,distance,table_error``) is written here
(:func:`write_long_csv`) and read back by :func:`lidarcam.datasets.cones.read_cone_table`.
Coordinates and distances are metres, NaN where the table has no value.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarcam.io import write_text_atomic

LONG_COLUMNS = ("cone", "sensor", "true_x", "true_y", "true_distance", "x", "y", "distance")
LONG_OPTIONAL = ("table_error",)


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
        return ConeRecords(**{k: getattr(self, k)[mask] for k in RECORD_FIELDS})


RECORD_FIELDS = tuple(ConeRecords.__dataclass_fields__)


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


class RecordBuilder:
    """Collects records one measurement at a time (missing fields are NaN)."""

    def __init__(self) -> None:
        self.values: dict[str, list] = {k: [] for k in RECORD_FIELDS}

    def add(self, **kw) -> None:
        for k in RECORD_FIELDS:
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


# --------------------------------------------------------------------------- export


def _fmt(value: float) -> str:
    return "" if not np.isfinite(value) else format(float(value), ".10g")


def long_csv_text(records: ConeRecords) -> str:
    """The records as canonical long CSV text (header + one line per measurement)."""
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
