"""Cone-distance benchmark: which sensor to trust at which distance, and what is wrong
with the table.

Input is :class:`lidarcam.datasets.cones.ConeRecords` (tape-measured truth and what each
sensor reported, per cone). Every range error is recomputed here as
``measured distance - true distance`` (metres; the distance columns, or ``hypot(x, y)``
where a table has coordinates only); a table's own error column is never used for the
statistics, only compared with the recomputed value.

Statistics are over all rows as given (duplicates and suspicious rows included); the
findings say which rows are suspicious and why, so a reader can judge. Finding kinds:

- ``duplicate_rows``: rows repeating another row in every value (``sensor`` null when the
  whole table line repeats, for every sensor).
- ``mirrored_axis``: a measurement that matches the truth far better with the sign of one
  coordinate flipped.
- ``implausible_column``: a column that cannot be a measurement: one coordinate a fixed
  fraction of another, or a distance that disagrees with its own x/y.
- ``error_column_mismatch``: rows where the table's error column disagrees with the error
  recomputed from the distances under the convention the column follows elsewhere
  (absolute or signed, detected).
- ``flipped_error_sign``: (an addition to the four kinds of the issue) a signed error that
  fits the error trend of its sensor only with its sign flipped.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lidarcam.datasets.cones import (
    ConeRecords,
    ConeTable,
    measured_distance_m,
    read_cone_tables,
    true_distance_m,
    write_long_csv,
)
from lidarcam.errors import ConfigError, DataError
from lidarcam.io import save_figure, write_json

log = logging.getLogger(__name__)

FINDING_KINDS = (
    "duplicate_rows",
    "mirrored_axis",
    "implausible_column",
    "error_column_mismatch",
    "flipped_error_sign",
)

DEFINITIONS = {
    "error": "signed range error = measured distance - true distance, metres, recomputed "
    "from the table's distance columns (hypot(x, y) where a distance column is absent)",
    "n": "measurements of the sensor with a range error",
    "mean_abs_error_m": "mean of |error|",
    "median_abs_error_m": "median of |error|",
    "rmse_m": "root mean square of error",
    "max_abs_error_m": "largest |error|",
    "bias_m": "mean of the signed error (positive: the sensor reads too far)",
    "slope_per_m": "least-squares slope of signed error against true distance (metres of "
    "error per metre of distance); intercept_m is that line's value at 0 m",
    "by_distance": "the same statistics per true-distance bin [min_m, max_m) (max_m null: "
    "open-ended)",
    "position_error_m": "2-D error hypot(x - true_x, y - true_y) where the sensor and the "
    "truth both have x and y: n, mean, median, rmse, max (metres)",
    "table_error_column": "the table's own error column: its detected convention and how many "
    "rows agree with the recomputed error",
    "without_flagged_rows": "the error statistics again without the repeats of duplicate rows "
    "(not those that may be chance) and without flipped_error_sign rows (left_out names "
    "them); the main statistics keep all rows as given",
    "best_by_distance": "per distance bin, the sensors ranked by mean |error| over the rows "
    "as given",
}


@dataclass(frozen=True)
class ConeBenchSettings:
    """Settings of the cone benchmark (dumped next to every output).

    Attributes:
        bins_m: true-distance bin edges for ``by_distance``, increasing, metres; the last
            bin is open-ended ([10, inf) by default).
        sensor_name: sensor name for pairs tables (default: the file stem).
        per_table: keep each table's sensors apart (``<sensor> (<file stem>)``) instead of
            merging them by name.
        error_tolerance_m: a table error agrees with the recomputed one within this.
        distance_tolerance_m: a distance column agrees with hypot(x, y) within this.
        mirror_max_ratio: flipping a coordinate's sign must cut the 2-D error below this
            fraction of the unflipped error ...
        mirror_min_gain_m: ... and by at least this many metres.
        fraction_max: a coordinate column equal to ``k`` times another column of the same
            sensor (to the rounding of its decimals) with ``|k|`` at most this is implausible.
        min_rows: rows needed before a whole column is judged (proportional columns,
            error-sign trend).
        flip_sigma: a signed error whose residual from the sensor's robust trend exceeds this
            many robust standard deviations ...
        flip_max_ratio: ... and whose residual with the sign flipped is below this fraction
            of it ...
        flip_min_gain_m: ... by at least this many metres, is reported as flipped, if at
            least ``flip_min_share`` of the sensor's errors have the sign of the trend there.
        figures: write the PNG figures.
    """

    bins_m: tuple[float, ...] = (0.0, 5.0, 10.0)
    sensor_name: str | None = None
    per_table: bool = False
    error_tolerance_m: float = 0.015
    distance_tolerance_m: float = 0.02
    mirror_max_ratio: float = 0.5
    mirror_min_gain_m: float = 0.25
    fraction_max: float = 0.5
    min_rows: int = 4
    flip_sigma: float = 3.0
    flip_max_ratio: float = 0.25
    flip_min_gain_m: float = 0.25
    flip_min_share: float = 0.8
    figures: bool = True

    def __post_init__(self) -> None:
        bins = tuple(float(b) for b in self.bins_m)
        object.__setattr__(self, "bins_m", bins)
        if not bins or any(not np.isfinite(b) or b < 0 for b in bins):
            raise ConfigError(f"bins_m must be finite distances >= 0, got {self.bins_m}")
        if any(b >= c for b, c in zip(bins, bins[1:])):
            raise ConfigError(f"bins_m must be strictly increasing, got {self.bins_m}")
        for name in (
            "error_tolerance_m",
            "distance_tolerance_m",
            "mirror_max_ratio",
            "mirror_min_gain_m",
            "fraction_max",
            "flip_sigma",
            "flip_max_ratio",
            "flip_min_gain_m",
            "flip_min_share",
        ):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"{name} must be > 0, got {value}")
        if self.flip_min_share > 1:
            raise ConfigError(f"flip_min_share must be <= 1, got {self.flip_min_share}")
        if self.min_rows < 2:
            raise ConfigError(f"min_rows must be >= 2, got {self.min_rows}")


# --------------------------------------------------------------------------- statistics


def range_errors_m(records: ConeRecords) -> np.ndarray:
    """(M,) float64 signed range error, metres: measured distance - true distance."""
    return measured_distance_m(records) - true_distance_m(records)


def position_errors_m(records: ConeRecords) -> np.ndarray:
    """(M,) float64 2-D position error, metres; NaN where x or y is missing."""
    return np.hypot(records.x_m - records.true_x_m, records.y_m - records.true_y_m)


def _round(value: float) -> float:
    """Reports keep micrometres: the tables are written in centimetres."""
    return round(float(value), 6)


def error_statistics(error_m: np.ndarray) -> dict:
    """n, mean/median/max of |error|, RMSE and bias (mean signed) of (N,) errors, metres.

    NaNs are skipped; statistics of an empty set are None.
    """
    e = np.asarray(error_m, dtype=np.float64)
    e = e[np.isfinite(e)]
    if e.size == 0:
        keys = ("mean_abs_error_m", "median_abs_error_m", "rmse_m", "max_abs_error_m", "bias_m")
        return {"n": 0, **dict.fromkeys(keys)}
    a = np.abs(e)
    return {
        "n": int(e.size),
        "mean_abs_error_m": _round(a.mean()),
        "median_abs_error_m": _round(np.median(a)),
        "rmse_m": _round(np.sqrt(np.mean(e**2))),
        "max_abs_error_m": _round(a.max()),
        "bias_m": _round(e.mean()),
    }


def linear_trend(true_m: np.ndarray, value_m: np.ndarray) -> tuple[float, float] | None:
    """(slope, intercept) of the least-squares line value = slope * true + intercept.

    None when fewer than two distinct distances are present.
    """
    ok = np.isfinite(true_m) & np.isfinite(value_m)
    t, v = np.asarray(true_m)[ok], np.asarray(value_m)[ok]
    if t.size < 2 or np.ptp(t) == 0:
        return None
    slope, intercept = np.polyfit(t, v, 1)
    return float(slope), float(intercept)


def by_distance(true_m: np.ndarray, error_m: np.ndarray, edges_m: Sequence[float]) -> list[dict]:
    """Error statistics per true-distance bin [edge_i, edge_i+1), the last bin open-ended.

    Rows nearer than the first edge are left out of the bins (say 0 to keep all).
    """
    out = []
    edges = list(edges_m) + [np.inf]
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (true_m >= lo) & (true_m < hi)
        out.append({
            "min_m": lo, "max_m": None if np.isinf(hi) else hi,
            **error_statistics(error_m[inside]),
        })  # fmt: skip
    return out


def position_statistics(position_error_m: np.ndarray) -> dict:
    """n, mean, median, rmse, max of (N,) 2-D position errors (NaN skipped), metres."""
    p = position_error_m[np.isfinite(position_error_m)]
    if p.size == 0:
        return {"n": 0, "mean": None, "median": None, "rmse": None, "max": None}
    return {
        "n": int(p.size),
        "mean": _round(p.mean()),
        "median": _round(np.median(p)),
        "rmse": _round(np.sqrt(np.mean(p**2))),
        "max": _round(p.max()),
    }


def sensor_summary(records: ConeRecords, settings: ConeBenchSettings) -> dict:
    """The statistics of one sensor's records (see :data:`DEFINITIONS`)."""
    t = true_distance_m(records)
    e = range_errors_m(records)
    trend = linear_trend(t, e)
    return {
        **error_statistics(e),
        "slope_per_m": _round(trend[0]) if trend else None,
        "intercept_m": _round(trend[1]) if trend else None,
        "by_distance": by_distance(t, e, settings.bins_m),
        "position_error_m": position_statistics(position_errors_m(records)),
    }


# --------------------------------------------------------------------------- findings


def _finding(
    kind: str,
    sensor: str | None,
    rows: list[str],
    detail: str,
    index: Sequence[int] = (),
    drop: Sequence[int] = (),
) -> dict:
    """A finding; ``_index`` (records it names) and ``_drop`` (records a cleaned statistic
    leaves out) are internal and not written to the summary."""
    return {
        "kind": kind,
        "sensor": sensor,
        "rows": [str(r) for r in rows],
        "detail": detail,
        "_index": [int(i) for i in index],
        "_drop": [int(i) for i in drop],
    }


def _key(values: np.ndarray) -> tuple:
    return tuple(None if not np.isfinite(v) else round(float(v), 9) for v in values)


_VALUE_FIELDS = ("true_x_m", "true_y_m", "true_distance_m", "x_m", "y_m", "distance_m",
                 "table_error_m")  # fmt: skip


def _describe_rows(records: ConeRecords, idx: Sequence[int]) -> str:
    return ", ".join(f"{records.cone[i]!r} (line {records.line[i]})" for i in idx)


def find_duplicate_rows(records: ConeRecords) -> list[dict]:
    """Rows repeating another row of the same sensor in every value.

    When the same rows repeat for every sensor they have, one finding with sensor None.
    """
    groups: dict[tuple[int, ...], dict[str, list[int]]] = {}
    for sensor in records.sensors:
        idx = np.flatnonzero(records.sensor == sensor)
        by_key: dict[tuple, list[int]] = {}
        for i in idx:
            values = np.array([getattr(records, f)[i] for f in _VALUE_FIELDS])
            by_key.setdefault(_key(values), []).append(int(i))
        for members in by_key.values():
            if len(members) > 1:
                rows = tuple(sorted(int(records.row[i]) for i in members))
                groups.setdefault(rows, {})[sensor] = members
    findings = []
    for rows, per_sensor in groups.items():
        present = set(records.sensor[np.isin(records.row, rows)].tolist())
        all_sensors = set(per_sensor) == present and len(present) > 1
        targets = [(None, sum(per_sensor.values(), []))] if all_sensors else per_sensor.items()
        for sensor, members in targets:
            members = sorted(members, key=lambda i: (records.row[i], records.line[i]))
            by_row: dict[int, int] = {}
            for i in members:
                by_row.setdefault(int(records.row[i]), i)  # first record of each row
            first, *repeats = by_row.values()
            names = [records.cone[i] for i in by_row.values()]
            if sensor is None:
                what = "every column, for every sensor"
            else:
                present_fields = [
                    f for f in ("x_m", "y_m", "distance_m", "table_error_m")
                    if np.isfinite(getattr(records, f)[first])
                ]  # fmt: skip
                labels = {
                    "x_m": "x",
                    "y_m": "y",
                    "distance_m": "Distance",
                    "table_error_m": "Error",
                }
                what = f"the truth and {sensor} " + ", ".join(labels[f] for f in present_fields)
            # independent measured numbers per row (a distance and its error count once)
            measured = [
                int(np.isfinite(records.x_m[i]))
                + int(np.isfinite(records.y_m[i]))
                + int(np.isfinite(records.distance_m[i]) or np.isfinite(records.table_error_m[i]))
                for i in members
            ]
            detail = (
                f"{_describe_rows(records, repeats)} repeat{'s' if len(repeats) == 1 else ''} "
                f"{records.cone[first]!r} (line {records.line[first]}) in {what}"
            )
            chance = sum(measured) / len(measured) <= 1.0 + 1e-9 and sensor is not None
            if chance:
                detail += (
                    ": with one measured number per row (a true distance and its error) such "
                    "repeats also happen by chance; check the source before dropping them"
                )
            else:
                detail += ": most likely the same measurement entered twice, so counted twice"
            repeated_rows = [int(records.row[i]) for i in repeats]
            drop = [] if chance else [i for i in members if int(records.row[i]) in repeated_rows]
            findings.append(
                _finding("duplicate_rows", sensor, names, detail + ".", index=members, drop=drop)
            )
    return findings


def find_mirrored_axes(records: ConeRecords, settings: ConeBenchSettings) -> list[dict]:
    """Measurements far nearer the truth with the sign of x (or y) flipped, per sensor."""
    findings = []
    err = position_errors_m(records)
    for sensor in records.sensors:
        mine = records.sensor == sensor
        for axis in ("x", "y"):
            coord = getattr(records, f"{axis}_m")
            flipped_x = -records.x_m if axis == "x" else records.x_m
            flipped_y = -records.y_m if axis == "y" else records.y_m
            err_flip = np.hypot(flipped_x - records.true_x_m, flipped_y - records.true_y_m)
            with np.errstate(invalid="ignore"):
                hit = (
                    mine
                    & np.isfinite(err)
                    & np.isfinite(err_flip)
                    & (err_flip <= settings.mirror_max_ratio * err)
                    & (err - err_flip >= settings.mirror_min_gain_m)
                )
            idx = np.flatnonzero(hit)
            if idx.size == 0:
                continue
            n_xy = int(np.sum(mine & np.isfinite(err)))
            parts = [
                f"{records.cone[i]} (line {records.line[i]}): {axis} {coord[i]:+.2f} vs true "
                f"{getattr(records, f'true_{axis}_m')[i]:+.2f}, 2-D error {err[i]:.2f} m -> "
                f"{err_flip[i]:.2f} m flipped"
                for i in idx
            ]
            scope = (
                f"all {n_xy} rows: {sensor} uses the opposite {axis} axis; "
                if idx.size == n_xy
                else f"{idx.size} of {n_xy} rows: "
            )
            detail = (
                f"{scope}{sensor} {axis} has the wrong sign: " + "; ".join(parts) + ". The range "
                "is unaffected; the 2-D position errors of these rows are not."
            )
            findings.append(
                _finding("mirrored_axis", sensor, records.cone[idx].tolist(), detail, index=idx)
            )
    return findings


def _decimals(values: np.ndarray) -> int:
    """Decimal places the values were written with (at most 6)."""
    v = np.abs(values[np.isfinite(values)])
    for d in range(7):
        scaled = v * 10.0**d
        if np.all(np.abs(scaled - np.round(scaled)) < 1e-6 * np.maximum(1.0, scaled)):
            return d
    return 6


def _proportional(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float] | None:
    """(k, max |a - k b|, rounding tolerance) for a fit a = k b through 0, or None."""
    ok = np.isfinite(a) & np.isfinite(b) & (np.abs(b) > 1e-9)
    if ok.sum() == 0 or np.ptp(a[ok]) == 0:
        return None
    k = float(np.sum(a[ok] * b[ok]) / np.sum(b[ok] ** 2))  # least squares through 0
    dev = float(np.max(np.abs(a[ok] - k * b[ok])))
    tol = 0.5 * 10.0 ** -_decimals(a[ok]) + abs(k) * 0.5 * 10.0 ** -_decimals(b[ok]) + 1e-9
    return k, dev, tol


def _column_name(sensor: str | None, field: str) -> str:
    label = {"x_m": "x", "y_m": "y", "distance_m": "Distance"}[field]
    return f"True {label}" if sensor is None else f"{sensor} {label}"


def find_implausible_columns(records: ConeRecords, settings: ConeBenchSettings) -> list[dict]:
    """Columns that cannot be measurements.

    - a sensor's x or y equal (to its rounding) to a fixed fraction ``k`` (|k| <=
      ``fraction_max``) of another of its columns, on all of at least ``min_rows`` rows,
      while the truth columns have no such relation;
    - a distance column that disagrees with hypot(x, y) of the same row (sensor or truth).
    """
    findings = []
    for sensor in records.sensors:
        r = records.select(records.sensor == sensor)
        flagged = set()
        for fa in ("x_m", "y_m"):
            for fb in ("x_m", "y_m", "distance_m"):
                if fa == fb or fa in flagged:
                    continue
                a, b = getattr(r, fa), getattr(r, fb)
                ok = np.isfinite(a) & np.isfinite(b)
                if ok.sum() < settings.min_rows:
                    continue
                fit = _proportional(a[ok], b[ok])
                if fit is None or abs(fit[0]) > settings.fraction_max or fit[1] > fit[2]:
                    continue
                ta, tb = getattr(r, f"true_{fa}")[ok], getattr(r, f"true_{fb}")[ok]
                truth_fit = _proportional(ta, tb)
                if truth_fit is not None and truth_fit[1] <= max(truth_fit[2], 0.05):
                    continue  # the truth has the same relation: a real layout
                k, dev, _ = fit
                flagged.add(fa)
                detail = (
                    f"{_column_name(sensor, fa)} = {k:.2g} * {_column_name(sensor, fb)} on all "
                    f"{int(ok.sum())} rows (largest deviation {dev:.4f} m, within the rounding "
                    f"of the written values), while {_column_name(None, fa)} is not "
                    f"proportional to {_column_name(None, fb)}: a derived placeholder, not a "
                    f"measurement. {sensor}'s 2-D position errors are meaningless"
                )
                if fa == "y_m" and "distance_m" != fb:
                    detail += (
                        f" and its Distance is essentially its x: only the range error of "
                        f"{sensor} can be judged"
                    )
                findings.append(
                    _finding("implausible_column", sensor, r.cone[ok].tolist(), detail + ".")
                )
    for sensor in [None, *records.sensors]:
        r = records if sensor is None else records.select(records.sensor == sensor)
        if sensor is None:  # truth: one row per table row
            _, first = np.unique(r.row, return_index=True)
            r = r.select(np.isin(np.arange(len(r)), first))
            x, y, d = r.true_x_m, r.true_y_m, r.true_distance_m
        else:
            x, y, d = r.x_m, r.y_m, r.distance_m
        ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(d)
        dev = np.where(ok, np.abs(d - np.hypot(x, y)), 0.0)
        bad = np.flatnonzero(dev > settings.distance_tolerance_m)
        if bad.size:
            parts = [
                f"{r.cone[i]} (line {r.line[i]}): {d[i]:.3f} vs {np.hypot(x[i], y[i]):.3f}"
                for i in bad
            ]
            detail = (
                f"{_column_name(sensor, 'distance_m')} disagrees with hypot(x, y) of the same "
                f"row by more than {settings.distance_tolerance_m} m on {bad.size} of "
                f"{int(ok.sum())} rows: " + "; ".join(parts)
            )
            findings.append(_finding("implausible_column", sensor, r.cone[bad].tolist(), detail))
    return findings


_CONVENTIONS = ("absolute", "signed (measured - true)", "signed (true - measured)")


def error_column_conventions(
    records: ConeRecords, settings: ConeBenchSettings
) -> dict[tuple[str, str], dict]:
    """Per (sensor, source file) with an error column: its detected convention.

    Returns {(sensor, source): {"convention", "matching", "n", "tolerance_m", "mismatch"
    (indices into records)}}; the convention is the one most rows agree with.
    """
    out = {}
    e = range_errors_m(records)
    for sensor in records.sensors:
        for source in dict.fromkeys(records.source[records.sensor == sensor].tolist()):
            mine = (records.sensor == sensor) & (records.source == source)
            mine &= np.isfinite(records.table_error_m) & np.isfinite(e)
            idx = np.flatnonzero(mine)
            if idx.size == 0:
                continue
            table = records.table_error_m[idx]
            candidates = (np.abs(e[idx]), e[idx], -e[idx])
            agree = [np.abs(table - c) <= settings.error_tolerance_m for c in candidates]
            best = int(np.argmax([a.sum() for a in agree]))
            convention = _CONVENTIONS[best]
            if best == 0 and agree[1].sum() == agree[0].sum():
                convention = "absolute or signed (measured - true): no negative errors"
            out[(sensor, source)] = {
                "convention": convention,
                "matching": int(agree[best].sum()),
                "n": int(idx.size),
                "tolerance_m": settings.error_tolerance_m,
                "recomputed": candidates[best],
                "index": idx,
                "mismatch": idx[~agree[best]],
            }
    return out


def find_error_column_mismatches(
    records: ConeRecords, conventions: dict[tuple[str, str], dict]
) -> list[dict]:
    """Rows whose table error disagrees with the recomputed one under the column's convention."""
    findings = []
    for (sensor, source), c in conventions.items():
        if c["mismatch"].size == 0:
            continue
        recomputed = dict(zip(c["index"].tolist(), c["recomputed"].tolist()))
        parts = [
            f"{records.cone[i]} (line {records.line[i]}): table {records.table_error_m[i]:.3f}, "
            f"recomputed {recomputed[int(i)]:.3f}"
            for i in c["mismatch"]
        ]
        detail = (
            f"{Path(source).name}: the {sensor} error column is {c['convention']} on "
            f"{c['matching']} of {c['n']} rows (within {c['tolerance_m']} m) but not on "
            f"{c['mismatch'].size}: " + "; ".join(parts) + ". The statistics use the recomputed "
            "errors."
        )
        findings.append(
            _finding(
                "error_column_mismatch",
                sensor,
                records.cone[c["mismatch"]].tolist(),
                detail,
                index=c["mismatch"],
            )
        )
    return findings


def theil_sen(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Robust line y = slope * x + intercept: median of pairwise slopes (Theil-Sen), and the
    intercept median(y) - slope * median(x). Needs two distinct x values."""
    if x.size > 1500:  # bound the O(n^2) pairs: a seeded subset estimates the median well
        keep = np.random.default_rng(0).choice(x.size, 1500, replace=False)
        x, y = x[keep], y[keep]
    i, j = np.triu_indices(x.size, k=1)
    dx = x[j] - x[i]
    keep = dx != 0
    slope = float(np.median((y[j] - y[i])[keep] / dx[keep]))
    return slope, float(np.median(y) - slope * np.median(x))


def find_flipped_error_signs(records: ConeRecords, settings: ConeBenchSettings) -> list[dict]:
    """Signed errors that fit their sensor's robust (Theil-Sen) trend only when negated."""
    findings = []
    for sensor in records.sensors:
        idx = np.flatnonzero(records.sensor == sensor)
        r = records.select(idx)
        t, e = true_distance_m(r), range_errors_m(r)
        ok = np.isfinite(t) & np.isfinite(e)
        if ok.sum() < settings.min_rows or np.ptp(t[ok]) == 0:
            continue
        slope, intercept = theil_sen(t[ok], e[ok])
        trend = slope * t + intercept
        resid, resid_flip = e - trend, -e - trend
        mad = np.median(np.abs(resid[ok] - np.median(resid[ok])))
        sigma = max(1.4826 * mad, 0.01)
        with np.errstate(invalid="ignore"):
            hit = (
                ok
                & (np.abs(resid) > settings.flip_sigma * sigma)
                & (np.abs(resid_flip) < settings.flip_max_ratio * np.abs(resid))
                & (np.abs(resid) - np.abs(resid_flip) >= settings.flip_min_gain_m)
            )
        # only a sensor whose errors nearly all have one sign can have "wrong-sign" errors
        share = {
            sign: float(np.mean(np.sign(e[ok]) == sign)) for sign in (-1.0, 1.0)
        }  # fmt: skip
        hit &= np.array([share.get(float(np.sign(v)), 0.0) for v in trend]) >= (
            settings.flip_min_share
        )
        sel = np.flatnonzero(hit)
        if sel.size == 0:
            continue
        parts = [
            f"{r.cone[i]} (line {r.line[i]}): {e[i]:+.2f} m at {t[i]:.2f} m, trend "
            f"{trend[i]:+.2f} m ({abs(resid[i]) / sigma:.1f} sigma off; "
            f"{abs(resid_flip[i]) / sigma:.1f} sigma with the sign flipped)"
            for i in sel
        ]
        detail = (
            f"{sel.size} of {int(ok.sum())} {sensor} errors have the opposite sign of the "
            f"robust error trend ({slope:+.3f} m/m, {intercept:+.2f} m at 0 m; sigma "
            f"{sigma:.2f} m) and of {share[float(np.sign(trend[sel[0]]))]:.0%} of its errors, "
            "while their size fits it: " + "; ".join(parts) + "."
        )
        measured = np.round(measured_distance_m(r)[sel], 2)
        values, counts = np.unique(measured, return_counts=True)
        if counts.max() > 1:
            detail += (
                f" {counts.max()} of them imply the same measured distance "
                f"{values[np.argmax(counts)]:.2f} m: either the sign was entered wrongly or the "
                "sensor locked onto the same wrong object; either way not a plain error sample."
            )
        findings.append(
            _finding(
                "flipped_error_sign",
                sensor,
                r.cone[sel].tolist(),
                detail,
                index=idx[sel],
                drop=idx[sel],
            )  # fmt: skip
        )
    return findings


def find_problems(records: ConeRecords, settings: ConeBenchSettings) -> list[dict]:
    """All findings, grouped by kind (see :data:`FINDING_KINDS`)."""
    findings = (
        find_duplicate_rows(records)
        + find_mirrored_axes(records, settings)
        + find_implausible_columns(records, settings)
        + find_error_column_mismatches(records, error_column_conventions(records, settings))
        + find_flipped_error_signs(records, settings)
    )
    return sorted(findings, key=lambda f: FINDING_KINDS.index(f["kind"]))


# --------------------------------------------------------------------------- the benchmark


def benchmark_cones(
    records: ConeRecords,
    settings: ConeBenchSettings | None = None,
    tables: Sequence[ConeTable] = (),
) -> dict:
    """Per-sensor statistics and data-quality findings of cone measurements.

    Args:
        records: the measurements (e.g. from :func:`read_cone_tables`).
        settings: thresholds and bins (defaults: :class:`ConeBenchSettings`).
        tables: the tables read, described in the summary when given.

    Returns:
        the ``summary.json`` dict: ``sensors``, ``findings``, ``tables``, ``settings``,
        ``definitions``.
    """
    settings = settings or ConeBenchSettings()
    if len(records) == 0:
        raise DataError("no cone measurements to benchmark")
    conventions = error_column_conventions(records, settings)
    error_headers = {
        (f"{s} ({t.path.stem})" if settings.per_table else s, str(t.path)): h
        for t in tables
        for s, h in t.error_columns.items()
    }
    findings = find_problems(records, settings)
    dropped = np.zeros(len(records), bool)
    for f in findings:
        dropped[f["_drop"]] = True
    derived = {str(t.path) for t in tables if t.layout == "pairs"}
    sensors = {}
    for sensor in records.sensors:
        mine = records.sensor == sensor
        summary = sensor_summary(records.select(mine), settings)
        columns = [
            {
                "source": source,
                "header": error_headers.get((sensor, source)),
                **{k: c[k] for k in ("convention", "matching", "n", "tolerance_m")},
            }
            if source not in derived
            else {
                "source": source,
                "header": error_headers.get((sensor, source)),
                "convention": "signed, as its header says (the measured distance is derived "
                "from it, so it cannot be checked)",
                "matching": None,
                "n": c["n"],
                "tolerance_m": None,
            }
            for (s, source), c in conventions.items()
            if s == sensor
        ]
        summary["table_error_column"] = columns
        kept = records.select(mine & ~dropped)
        summary["without_flagged_rows"] = {
            **error_statistics(range_errors_m(kept)),
            "left_out": records.cone[mine & dropped].tolist(),
        }
        sensors[sensor] = summary
    return {
        "sensors": sensors,
        "best_by_distance": best_by_distance(sensors),
        "findings": [{k: v for k, v in f.items() if not k.startswith("_")} for f in findings],
        "tables": [
            {
                "path": str(t.path),
                "layout": t.layout,
                "separator": t.separator,
                "measurements": len(t.records),
                "sensors": t.records.sensors,
                "missing": t.missing,
                "ignored_lines": list(t.ignored_lines),
                "ignored_columns": list(t.ignored_columns),
            }
            for t in tables
        ],
        "settings": asdict(settings),
        "definitions": DEFINITIONS,
    }


def best_by_distance(sensors: dict) -> list[dict]:
    """Per distance bin, the sensors ranked by mean |error| (sensors with no row there left
    out): which sensor to trust at which distance, on the rows as given."""
    out = []
    names = list(sensors)
    if not names:
        return out
    for k, b in enumerate(sensors[names[0]]["by_distance"]):
        ranking = sorted(
            (
                {"sensor": name, "n": s["by_distance"][k]["n"],
                 "mean_abs_error_m": s["by_distance"][k]["mean_abs_error_m"]}
                for name, s in sensors.items()
                if s["by_distance"][k]["n"]
            ),
            key=lambda item: item["mean_abs_error_m"],
        )  # fmt: skip
        out.append({"min_m": b["min_m"], "max_m": b["max_m"], "ranking": ranking})
    return out


def flagged_indices(records: ConeRecords, findings: Sequence[dict], kinds=FINDING_KINDS):
    """(M,) bool: records named by the findings of the given kinds (row-level findings;
    a whole-column ``implausible_column`` finding marks none)."""
    out = np.zeros(len(records), bool)
    for f in findings:
        if f["kind"] in kinds:
            out[f.get("_index", [])] = True
    return out


# --------------------------------------------------------------------------- figures

_MARKS = {
    "duplicate_rows": dict(marker="s", s=110, edgecolors="0.35", linewidths=1.2,
                           label="repeated row"),
    "flipped_error_sign": dict(marker="o", s=110, edgecolors="red", linewidths=1.4,
                               label="wrong-sign error"),
    "error_column_mismatch": dict(marker="D", s=90, edgecolors="purple", linewidths=1.2,
                                  label="table error disagrees"),
}  # fmt: skip
_COLOURS = ("tab:orange", "tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def plot_errors_by_distance(
    records: ConeRecords, summary: dict, settings: ConeBenchSettings | None = None
):
    """Figure: per sensor, |error| and signed error against true distance, with trends.

    Rows are sensors; flagged rows (see the findings) are ringed in red.
    """
    plt = _pyplot()
    sensors = records.sensors
    fig, axes = plt.subplots(
        len(sensors), 2, figsize=(11, 3.4 * len(sensors)), squeeze=False, constrained_layout=True
    )
    findings = find_problems(records, settings or ConeBenchSettings())
    marks = [(flagged_indices(records, findings, (kind,)), style) for kind, style in _MARKS.items()]
    for k, sensor in enumerate(sensors):
        mine = records.sensor == sensor
        r = records.select(mine)
        t, e = true_distance_m(r), range_errors_m(r)
        stats = summary["sensors"][sensor]
        colour = _COLOURS[k % len(_COLOURS)]
        grid = np.linspace(0, np.nanmax(t) * 1.05, 50)
        for j, (values, label) in enumerate(((np.abs(e), "|error| (m)"), (e, "signed error (m)"))):
            ax = axes[k, j]
            ax.scatter(t, values, s=22, color=colour, zorder=3, label=f"{sensor} (n={len(r)})")
            for flagged, style in marks:
                ring = flagged[mine]
                if ring.any():
                    ax.scatter(t[ring], values[ring], facecolors="none", zorder=4, **style)
            trend = linear_trend(t, values)
            if trend:
                ax.plot(grid, trend[0] * grid + trend[1], color="k", lw=1, ls="--",
                        label=f"least-squares fit: {trend[0]:.3f} x d "
                        f"{'-' if trend[1] < 0 else '+'} {abs(trend[1]):.2f} m")  # fmt: skip
            if j == 1:
                ax.axhline(0, color="0.6", lw=0.8)
            ax.set_xlim(0, grid[-1])
            ax.set_xlabel("true distance (m)")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="best", framealpha=0.8)
        axes[k, 0].set_title(
            f"{sensor}: mean |error| {stats['mean_abs_error_m']:.2f} m, "
            f"median {stats['median_abs_error_m']:.2f} m",
            fontsize=10,
        )
        axes[k, 1].set_title(
            f"{sensor}: bias {stats['bias_m']:+.2f} m, RMSE {stats['rmse_m']:.2f} m", fontsize=10
        )
    fig.suptitle(
        "Range error against tape-measured distance (error = measured - true; all rows as given)"
    )
    return fig


def plot_top_view(records: ConeRecords, summary: dict, settings: ConeBenchSettings | None = None):
    """Figure: top view of the truth and each sensor's measured position per cone.

    One panel per table with coordinates; x forward (up), y left (to the left). None when
    no measurement has both coordinates.
    """
    has_xy = np.isfinite(records.x_m) & np.isfinite(records.y_m)
    has_xy &= np.isfinite(records.true_x_m) & np.isfinite(records.true_y_m)
    sources = list(dict.fromkeys(records.source[has_xy].tolist()))
    if not sources:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(
        1, len(sources), figsize=(7.5 * len(sources), 8.5), squeeze=False, constrained_layout=True
    )
    findings = find_problems(records, settings or ConeBenchSettings())
    flagged = flagged_indices(records, findings, kinds=("mirrored_axis",))
    for ax, source in zip(axes[0], sources):
        here = has_xy & (records.source == source)
        _, first = np.unique(records.row[here], return_index=True)
        truth = records.select(here).select(first)
        ax.scatter(truth.true_y_m, truth.true_x_m, s=70, marker="^", color="k",
                   zorder=5, label="truth (tape)")  # fmt: skip
        labels: dict[tuple, list[str]] = {}
        for i in range(len(truth)):
            at = (round(truth.true_y_m[i], 3), round(truth.true_x_m[i], 3))
            labels.setdefault(at, []).append(str(truth.cone[i]).split("/")[-1])
        for (y, x), names in labels.items():
            ax.annotate(" = ".join(names), (y, x), xytext=(7, -3), textcoords="offset points",
                        fontsize=7)  # fmt: skip
        implausible = {f["sensor"] for f in summary["findings"]
                       if f["kind"] == "implausible_column"}  # fmt: skip
        for k, sensor in enumerate(records.sensors):
            mine = here & (records.sensor == sensor)
            if not mine.any():
                continue
            r = records.select(mine)
            colour = _COLOURS[k % len(_COLOURS)]
            ax.plot(np.vstack([r.true_y_m, r.y_m]), np.vstack([r.true_x_m, r.x_m]),
                    color=colour, lw=0.8, alpha=0.7)  # fmt: skip
            note = " (implausible column, see findings)" if sensor in implausible else ""
            ax.scatter(r.y_m, r.x_m, s=28, color=colour, zorder=4, label=sensor + note)
            ring = flagged[mine]
            if ring.any():
                ax.scatter(r.y_m[ring], r.x_m[ring], s=120, facecolors="none", edgecolors="red",
                           linewidths=1.4, zorder=6, label=f"{sensor}: mirrored axis")  # fmt: skip
        ax.set_aspect("equal", adjustable="datalim")
        ax.invert_xaxis()  # y to the left
        ax.set_xlabel("y (m, left +)")
        ax.set_ylabel("x (m, forward)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", framealpha=0.9)
        ax.set_title(f"{Path(source).name}: truth and measurements", fontsize=10)
    return fig


def _pyplot():
    from lidarcam.figures import pyplot

    return pyplot()


# --------------------------------------------------------------------------- one call


def run_cone_bench(
    paths: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    settings: ConeBenchSettings | None = None,
) -> dict:
    """Read the tables, benchmark them and write everything into ``out_dir``.

    Writes ``summary.json``, ``settings.json``, ``cones_long.csv`` (the canonical long
    export of all measurements) and, if ``settings.figures``, ``errors_by_distance.png`` and
    ``top_view.png`` (when coordinates exist). Returns the summary with ``outputs``.
    """
    settings = settings or ConeBenchSettings()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise DataError(f"{out}: output path exists and is not a directory")
    tables, records = read_cone_tables(paths, settings.sensor_name, settings.per_table)
    summary = benchmark_cones(records, settings, tables)
    outputs = ["summary.json", "settings.json", "cones_long.csv"]
    out.mkdir(parents=True, exist_ok=True)
    write_long_csv(out / "cones_long.csv", records)
    write_json(out / "settings.json", asdict(settings))
    if settings.figures:
        fig = plot_errors_by_distance(records, summary, settings)
        save_figure(fig, out / "errors_by_distance.png")
        outputs.append("errors_by_distance.png")
        fig = plot_top_view(records, summary, settings)
        if fig is not None:
            save_figure(fig, out / "top_view.png")
            outputs.append("top_view.png")
    summary["outputs"] = outputs
    write_json(out / "summary.json", summary)
    return summary
