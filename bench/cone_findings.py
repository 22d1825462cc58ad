"""Table-quality findings of cone measurements: what is suspicious in a table, and why.

A finding is ``{"kind", "sensor", "rows", "detail"}`` (plus the internal ``_index``: the
records it names, and ``_drop``: the records a cleaned statistic leaves out). Kinds:

- ``duplicate_rows``: rows repeating another row in every value (``sensor`` null when the
  whole table line repeats, for every sensor).
- ``mirrored_axis``: a measurement that matches the truth far better with the sign of one
  coordinate flipped.
- ``implausible_column``: a column that cannot be a measurement: one coordinate a fixed
  fraction of another, or a distance that disagrees with its own x/y.
- ``error_column_mismatch``: rows where the table's error column disagrees with the error
  recomputed from the distances under the convention the column follows elsewhere
  (absolute or signed, detected).
- ``flipped_error_sign``: a signed error that fits the error trend of its sensor only with
  its sign flipped.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.bench.cone_stats import position_errors_m, range_errors_m, theil_sen
from lidarcam.datasets.cones import ConeRecords, measured_distance_m, true_distance_m

FINDING_KINDS = (
    "duplicate_rows",
    "mirrored_axis",
    "implausible_column",
    "error_column_mismatch",
    "flipped_error_sign",
)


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


def flagged_indices(records: ConeRecords, findings: Sequence[dict], kinds=FINDING_KINDS):
    """(M,) bool: records named by the findings of the given kinds (row-level findings;
    a whole-column ``implausible_column`` finding marks none)."""
    out = np.zeros(len(records), bool)
    for f in findings:
        if f["kind"] in kinds:
            out[f.get("_index", [])] = True
    return out
