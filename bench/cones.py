"""Cone-distance benchmark: which sensor to trust at which distance, and what is wrong
with the table.

Input is :class:`lidarcam.datasets.cones.ConeRecords` (tape-measured truth and what each
sensor reported, per cone). Every range error is recomputed as ``measured distance - true
distance`` (metres; the distance columns, or ``hypot(x, y)`` where a table has coordinates
only); a table's own error column is never used for the statistics, only compared with the
recomputed value.

Statistics (:mod:`lidarcam.bench.cone_stats`) are over all rows as given (duplicates and
suspicious rows included); the findings (:mod:`lidarcam.bench.cone_findings`) say which
rows are suspicious and why, so a reader can judge. The figures are drawn by
:mod:`lidarcam.bench.cone_plots`. This module assembles the summary and writes the files.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from lidarcam.bench.cone_findings import error_column_conventions, find_problems
from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.bench.cone_stats import (
    best_by_distance,
    range_error_statistics,
    range_errors_m,
    sensor_summary,
)
from lidarcam.datasets.cones import ConeRecords, ConeTable, read_cone_tables, write_long_csv
from lidarcam.errors import DataError
from lidarcam.io import save_figure, write_json

log = logging.getLogger(__name__)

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
        summary["table_error_column"] = table_error_columns(
            sensor, conventions, error_headers, derived
        )
        kept = records.select(mine & ~dropped)
        summary["without_flagged_rows"] = {
            **range_error_statistics(range_errors_m(kept)),
            "left_out": records.cone[mine & dropped].tolist(),
        }
        sensors[sensor] = summary
    return {
        "sensors": sensors,
        "best_by_distance": best_by_distance(sensors),
        "findings": [{k: v for k, v in f.items() if not k.startswith("_")} for f in findings],
        "tables": [describe_table(t) for t in tables],
        "settings": asdict(settings),
        "definitions": DEFINITIONS,
    }


def table_error_columns(
    sensor: str,
    conventions: dict[tuple[str, str], dict],
    error_headers: dict[tuple[str, str], str],
    derived: set[str],
) -> list[dict]:
    """The ``table_error_column`` entries of one sensor: per source table, the error
    column's header, detected convention and agreement (``derived``: sources whose measured
    distance is derived from the error column, so it cannot be checked)."""
    columns = []
    for (s, source), c in conventions.items():
        if s != sensor:
            continue
        column = {"source": source, "header": error_headers.get((sensor, source))}
        if source in derived:
            column.update(
                convention="signed, as its header says (the measured distance is derived "
                "from it, so it cannot be checked)",
                matching=None,
                n=c["n"],
                tolerance_m=None,
            )
        else:
            column.update({k: c[k] for k in ("convention", "matching", "n", "tolerance_m")})
        columns.append(column)
    return columns


def describe_table(table: ConeTable) -> dict:
    """A table read, as the summary lists it: path, layout, separator, counts, what was
    missing or ignored."""
    return {
        "path": str(table.path),
        "layout": table.layout,
        "separator": table.separator,
        "measurements": len(table.records),
        "sensors": table.records.sensors,
        "missing": table.missing,
        "ignored_lines": list(table.ignored_lines),
        "ignored_columns": list(table.ignored_columns),
    }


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
        from lidarcam.bench.cone_plots import plot_errors_by_distance, plot_top_view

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


def format_table(summary: dict) -> str:
    """A short aligned text table of a cone summary: one line per sensor, the ranking per
    distance bin, the findings."""
    head = ("sensor", "n", "mean|e|", "median", "rmse", "max", "bias", "slope/m", "pos mean")
    rows = []
    for name, s in summary["sensors"].items():
        pos = s["position_error_m"]["mean"]

        def f(v, fmt=".3f"):
            return "-" if v is None else format(v, fmt)

        rows.append((
            name, str(s["n"]), f(s["mean_abs_error_m"]), f(s["median_abs_error_m"]),
            f(s["rmse_m"]), f(s["max_abs_error_m"]), f(s["bias_m"], "+.3f"),
            f(s["slope_per_m"], "+.3f"), f(pos),
        ))  # fmt: skip
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = [
        "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
        for r in [head, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.append("(metres; error = measured - true distance; pos = 2-D position error)")
    lines.append("mean |error| by true distance, best first:")
    for b in summary.get("best_by_distance", []):
        span = f"{b['min_m']:g}-{b['max_m']:g} m" if b["max_m"] is not None else (
            f">= {b['min_m']:g} m"
        )  # fmt: skip
        ranking = "  ".join(
            f"{r['sensor']} {r['mean_abs_error_m']:.3f} (n={r['n']})" for r in b["ranking"]
        )
        lines.append(f"  {span:>9}: {ranking or 'no rows'}")
    findings = summary["findings"]
    lines.append(f"findings: {len(findings)}")
    for item in findings:
        who = item["sensor"] or "all sensors"
        rows_text = ", ".join(item["rows"][:6]) + (" ..." if len(item["rows"]) > 6 else "")
        lines.append(f"  {item['kind']} [{who}] {rows_text}")
        lines.append(f"      {item['detail']}")
    return "\n".join(lines)
