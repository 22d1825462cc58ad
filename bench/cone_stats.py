"""Range and position statistics of cone measurements, per sensor and per distance bin.

Every range error is ``measured distance - true distance`` (metres), recomputed from the
distance columns (``hypot(x, y)`` where a table has coordinates only). The arithmetic is the
one of :func:`lidarcam.bench.summary.error_statistics`; the values are rounded to
micrometres (the tables are written in centimetres).
"""

from __future__ import annotations

import numpy as np

from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.bench.summary import bins_from_edges, error_statistics, in_bin
from lidarcam.datasets.cones import ConeRecords, measured_distance_m, true_distance_m

RANGE_KEYS = ("mean_abs_error_m", "median_abs_error_m", "rmse_m", "max_abs_error_m", "bias_m")


def range_errors_m(records: ConeRecords) -> np.ndarray:
    """(M,) float64 signed range error, metres: measured distance - true distance."""
    return measured_distance_m(records) - true_distance_m(records)


def position_errors_m(records: ConeRecords) -> np.ndarray:
    """(M,) float64 2-D position error, metres; NaN where x or y is missing."""
    return np.hypot(records.x_m - records.true_x_m, records.y_m - records.true_y_m)


def _round(value: float | None) -> float | None:
    """Reports keep micrometres: the tables are written in centimetres."""
    return None if value is None else round(float(value), 6)


def range_error_statistics(error_m: np.ndarray) -> dict:
    """n, mean/median/max of |error|, RMSE and bias (mean signed) of (N,) errors, metres.

    NaNs are skipped (``n`` counts the finite errors); statistics of an empty set are None.
    """
    s = error_statistics(np.asarray(error_m, dtype=np.float64))
    return {"n": s["n_estimated"], **{k: _round(s[k]) for k in RANGE_KEYS}}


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


def by_distance(true_m: np.ndarray, error_m: np.ndarray, edges_m) -> list[dict]:
    """Range-error statistics per true-distance bin [edge_i, edge_i+1), the last bin
    open-ended: ``min_m``, ``max_m`` (None when open) and :func:`range_error_statistics`.

    Rows nearer than the first edge are left out of the bins (say 0 to keep all).
    """
    return [
        {
            "min_m": lo, "max_m": None if np.isinf(hi) else hi,
            **range_error_statistics(error_m[in_bin(true_m, lo, hi)]),
        }
        for lo, hi in bins_from_edges(edges_m)
    ]  # fmt: skip


def position_statistics(position_error_m: np.ndarray) -> dict:
    """n, mean, median, rmse, max of (N,) 2-D position errors (NaN skipped), metres."""
    s = range_error_statistics(position_error_m)
    return {
        "n": s["n"],
        "mean": s["mean_abs_error_m"],
        "median": s["median_abs_error_m"],
        "rmse": s["rmse_m"],
        "max": s["max_abs_error_m"],
    }


def sensor_summary(records: ConeRecords, settings: ConeBenchSettings) -> dict:
    """The statistics of one sensor's records (see :data:`lidarcam.bench.cones.DEFINITIONS`)."""
    t = true_distance_m(records)
    e = range_errors_m(records)
    trend = linear_trend(t, e)
    return {
        **range_error_statistics(e),
        "slope_per_m": _round(trend[0]) if trend else None,
        "intercept_m": _round(trend[1]) if trend else None,
        "by_distance": by_distance(t, e, settings.bins_m),
        "position_error_m": position_statistics(position_errors_m(records)),
    }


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
