"""Is ``reliable`` reliable, is the 1-sigma honest: the reliability and calibration numbers
of ``lidarcam bench kitti`` over its scored per-object rows.

- :func:`reliability_summary`: ``reliable`` (share of the estimates flagged reliable),
  ``gross_reliable`` (reliable estimates more than 2 m off), ``reliable_within_0_5m`` (share
  of the reliable estimates within 0.5 m), ``sigma_coverage_1`` / ``sigma_coverage_2``
  (share of the estimates with |distance error| <= 1 / 2 ``distance_sigma_m``);
- :func:`sigma_calibration`: the same coverages per class, for the distance and the centre
  (the table ``bench kitti`` writes to ``sigma_calibration.json``);
- :func:`sigma_figure`: |error| against sigma, per class, with the 1- and 2-sigma lines.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

GROSS_ERROR_M = 2.0
GOOD_ERROR_M = 0.5


def _estimated(rows: Sequence[dict]) -> list[dict]:
    return [r for r in rows if r.get("distance_error_m") is not None]


def _coverage(rows: Sequence[dict], error_key: str, sigma_key: str, k: float) -> float | None:
    pairs = [
        (abs(r[error_key]), r[sigma_key])
        for r in rows
        if r.get(error_key) is not None and r.get(sigma_key) is not None
    ]
    if not pairs:
        return None
    return float(np.mean([e <= k * s for e, s in pairs]))


def reliability_summary(rows: Sequence[dict]) -> dict:
    """The reliability and 1-sigma coverage of per-object rows (``distance_error_m``,
    ``distance_sigma_m``, ``reliable``; rows without an estimate are not counted).

    Returns:
        ``n_estimated``, ``n_reliable``, ``reliable`` (share of the estimates), ``gross_reliable``
        (count of reliable estimates more than 2 m off), ``reliable_within_0_5m`` (share of the
        reliable ones), ``sigma_coverage_1``, ``sigma_coverage_2``; None where undefined.
    """
    est = _estimated(rows)
    rel = [r for r in est if r.get("reliable")]
    errors = np.array([abs(r["distance_error_m"]) for r in rel])
    return {
        "n_estimated": len(est),
        "n_reliable": len(rel),
        "reliable": len(rel) / len(est) if est else None,
        "gross_reliable": int((errors > GROSS_ERROR_M).sum()),
        "reliable_within_0_5m": float((errors <= GOOD_ERROR_M).mean()) if rel else None,
        "sigma_coverage_1": _coverage(est, "distance_error_m", "distance_sigma_m", 1.0),
        "sigma_coverage_2": _coverage(est, "distance_error_m", "distance_sigma_m", 2.0),
    }


def sigma_calibration(rows: Sequence[dict]) -> dict:
    """Per class (and ``all``): estimates, and the share within 1 and 2 sigma of the distance
    (``distance_sigma_m``) and of the centre (``center_sigma_m``)."""
    est = _estimated(rows)
    groups = {"all": est} | {
        c: [r for r in est if r["class"] == c] for c in sorted({r["class"] for r in est})
    }
    table = {}
    for name, group in groups.items():
        table[name] = {
            "n": len(group),
            "distance_within_1_sigma": _coverage(group, "distance_error_m", "distance_sigma_m", 1),
            "distance_within_2_sigma": _coverage(group, "distance_error_m", "distance_sigma_m", 2),
            "center_within_1_sigma": _coverage(group, "center_error_m", "center_sigma_m", 1),
            "center_within_2_sigma": _coverage(group, "center_error_m", "center_sigma_m", 2),
        }
    return table


def format_calibration(table: dict) -> str:
    """The calibration table as aligned text."""
    lines = [f"{'class':12s} {'n':>4s} {'d<=1s':>6s} {'d<=2s':>6s} {'c<=1s':>6s} {'c<=2s':>6s}"]

    def pct(v):
        return "-" if v is None else f"{v:.0%}"

    for name, t in table.items():
        lines.append(
            f"{name:12s} {t['n']:4d} {pct(t['distance_within_1_sigma']):>6s} "
            f"{pct(t['distance_within_2_sigma']):>6s} {pct(t['center_within_1_sigma']):>6s} "
            f"{pct(t['center_within_2_sigma']):>6s}"
        )
    return "\n".join(lines)


def sigma_figure(rows: Sequence[dict], path, title: str = "|distance error| against 1-sigma"):
    """Log-log scatter of |distance error| against ``distance_sigma_m`` per class, reliable
    estimates filled, with the lines |error| = sigma and = 2 sigma."""
    from lidarcam.figures import pyplot
    from lidarcam.io import save_figure

    plt = pyplot()
    est = [r for r in _estimated(rows) if r.get("distance_sigma_m") is not None]
    fig, ax = plt.subplots(figsize=(6.5, 5))
    markers = {"Car": "o", "Van": "s", "Pedestrian": "^", "Cyclist": "D"}
    for cls in sorted({r["class"] for r in est}):
        for reliable in (True, False):
            pts = [
                (r["distance_sigma_m"], max(abs(r["distance_error_m"]), 1e-3))
                for r in est
                if r["class"] == cls and bool(r.get("reliable")) == reliable
            ]
            if pts:
                x, y = zip(*pts, strict=True)
                ax.scatter(
                    x,
                    y,
                    marker=markers.get(cls, "o"),
                    facecolors=None if reliable else "none",
                    edgecolors=f"C{sorted(markers).index(cls) if cls in markers else 4}",
                    color=f"C{sorted(markers).index(cls) if cls in markers else 4}",
                    label=f"{cls} ({'reliable' if reliable else 'flagged'})",
                    alpha=0.8,
                )
    lo, hi = 1e-3, 10.0
    s = np.geomspace(lo, hi, 50)
    ax.plot(s, s, "k-", lw=0.8, label="|error| = sigma")
    ax.plot(s, 2 * s, "k--", lw=0.8, label="|error| = 2 sigma")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(0.01, hi)
    ax.set_ylim(lo, hi)
    ax.set_xlabel("distance_sigma_m (m)")
    ax.set_ylabel("|distance error| (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return save_figure(fig, path)
