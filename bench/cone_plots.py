"""Figures of the cone benchmark: range error against true distance per sensor, and a top
view of the truth and the measured positions; rows named by the findings are marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lidarcam.bench.cone_findings import find_problems, flagged_indices
from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.bench.cone_stats import linear_trend, range_errors_m
from lidarcam.datasets.cones import ConeRecords, true_distance_m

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
