"""The one range-error summary of the benchmarks: statistics of a set of errors, distance-bin
labels, and the grouping of per-object rows by class and by true-distance bin.

A set of errors is an (N,) array of signed errors (estimate - truth, metres); NaN marks an
object without an estimate. :func:`error_statistics` returns every statistic the benchmarks
report; each report keeps the keys it documents:

- :func:`range_error_summary`: the per-group summary of the KITTI-style benchmarks (``n``,
  ``share_without_estimate``, ``median_abs_distance_error_m``, ``p90_abs_distance_error_m``,
  ``median_center_error_m``) over rows holding ``distance_error_m`` and ``center_error_m``;
- :func:`grouped_statistics`: that summary over all rows, per class and per distance bin
  (labels ``"0-10"``, ..., ``"40+"``; see :func:`bin_label`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

STATISTICS = (
    "n",
    "n_estimated",
    "share_without_estimate",
    "mean_abs_error_m",
    "median_abs_error_m",
    "p90_abs_error_m",
    "max_abs_error_m",
    "rmse_m",
    "bias_m",
    "median_error_m",
)


def bins_from_edges(edges_m: Sequence[float]) -> tuple[tuple[float, float], ...]:
    """Bins ``[edge_i, edge_i+1)`` of increasing edges (metres), the last one open-ended
    (upper bound ``inf``)."""
    edges = [float(e) for e in edges_m] + [np.inf]
    return tuple(zip(edges[:-1], edges[1:], strict=True))


DISTANCE_BINS_M = bins_from_edges((0.0, 10.0, 20.0, 40.0))


def bin_label(lo_m: float, hi_m: float) -> str:
    """The label of the distance bin ``[lo_m, hi_m)``: ``"10-20"``, or ``"40+"`` when open."""
    return f"{lo_m:g}-{hi_m:g}" if np.isfinite(hi_m) else f"{lo_m:g}+"


def in_bin(distance_m: np.ndarray, lo_m: float, hi_m: float) -> np.ndarray:
    """(N,) bool: ``lo_m <= distance_m < hi_m`` (NaN distances are in no bin)."""
    d = np.asarray(distance_m, dtype=np.float64)
    return (d >= lo_m) & (d < hi_m)


def error_statistics(error_m: np.ndarray | Sequence[float | None]) -> dict:
    """Every statistic of a set of (N,) signed errors (metres); NaN, inf or None = no estimate.

    Returns:
        ``n`` (all N), ``n_estimated`` (finite errors), ``share_without_estimate``
        (``1 - n_estimated / n``, None when N = 0), and over the finite errors:
        ``mean_abs_error_m``, ``median_abs_error_m``, ``p90_abs_error_m``,
        ``max_abs_error_m``, ``rmse_m``, ``bias_m`` (mean signed error) and
        ``median_error_m`` (median signed error): floats, None when no error is finite.
    """
    if not isinstance(error_m, np.ndarray):
        error_m = [np.nan if v is None else v for v in error_m]
    e = np.asarray(error_m, dtype=np.float64).reshape(-1)
    n = int(e.size)
    e = e[np.isfinite(e)]
    out = {
        "n": n,
        "n_estimated": int(e.size),
        "share_without_estimate": 1 - e.size / n if n else None,
    }
    if e.size == 0:
        return {**out, **dict.fromkeys(STATISTICS[3:])}
    a = np.abs(e)
    return {
        **out,
        "mean_abs_error_m": float(a.mean()),
        "median_abs_error_m": float(np.median(a)),
        "p90_abs_error_m": float(np.percentile(a, 90)),
        "max_abs_error_m": float(a.max()),
        "rmse_m": float(np.sqrt(np.mean(e**2))),
        "bias_m": float(e.mean()),
        "median_error_m": float(np.median(e)),
    }


def row_values(rows: Sequence[dict], key: str) -> np.ndarray:
    """(N,) float64 of ``row[key]`` per row; NaN where the key is missing or None."""
    values = [row.get(key) for row in rows]
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def range_error_summary(
    rows: Sequence[dict], prefix: str = "", share_decimals: int | None = 4
) -> dict:
    """The range-error summary of per-object rows.

    Args:
        rows: dicts with ``<prefix>distance_error_m`` (signed, metres) and
            ``<prefix>center_error_m`` (metres), None where the object has no estimate.
        prefix: which estimate is summarised (``""``: LiDAR, ``"camera_"``: camera).
        share_decimals: ``share_without_estimate`` is rounded to these decimals (None: not).

    Returns:
        ``n`` (rows), ``share_without_estimate``, ``median_abs_distance_error_m``,
        ``p90_abs_distance_error_m``, ``median_center_error_m``; None where undefined.
    """
    distance = error_statistics(row_values(rows, f"{prefix}distance_error_m"))
    center = error_statistics(row_values(rows, f"{prefix}center_error_m"))
    share = distance["share_without_estimate"]
    if share is not None and share_decimals is not None:
        share = round(share, share_decimals)
    return {
        "n": distance["n"],
        "share_without_estimate": share,
        "median_abs_distance_error_m": distance["median_abs_error_m"],
        "p90_abs_distance_error_m": distance["p90_abs_error_m"],
        "median_center_error_m": center["median_abs_error_m"],
    }


def grouped_statistics(
    rows: Sequence[dict],
    summarise: Callable[[list[dict]], dict] = range_error_summary,
    distance_key: str = "true_distance_m",
    bins_m: Sequence[tuple[float, float]] = DISTANCE_BINS_M,
) -> dict:
    """A summary of rows over all of them, per class and per true-distance bin.

    Args:
        rows: dicts with ``class`` and ``distance_key`` (true distance, metres).
        summarise: rows -> summary dict (default :func:`range_error_summary`).
        bins_m: ``(lo, hi)`` bins, metres; every bin is listed, empty or not.

    Returns:
        ``{"all": ..., "by_class": {class: ...} (the classes present, sorted),
        "by_distance": {bin_label: ...}}``.
    """
    rows = list(rows)
    distance = row_values(rows, distance_key)
    by_class = {
        c: summarise([r for r in rows if r["class"] == c])
        for c in sorted({r["class"] for r in rows})
    }
    by_distance = {
        bin_label(lo, hi): summarise([r for r, keep in zip(rows, in_bin(distance, lo, hi)) if keep])
        for lo, hi in bins_m
    }
    return {"all": summarise(rows), "by_class": by_class, "by_distance": by_distance}
