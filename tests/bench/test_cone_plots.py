"""Cone benchmark figures: one row of panels per sensor, flagged rows marked, top view."""

from __future__ import annotations

import numpy as np

from lidarcam.bench.cone_plots import plot_errors_by_distance, plot_top_view
from lidarcam.bench.cones import benchmark_cones
from lidarcam.datasets.cones import read_cone_tables


def close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_errors_by_distance_has_two_panels_per_sensor(cones, tmp_path, rng):
    header = cones.HEADER + ",Lidar Distance"
    lines = cones.clean_rows(rng)
    rows = [f"{line},{float(line.split(',')[3]) + 0.02:.2f}" for line in lines]
    rows.append(rows[2].replace("C2", "C9", 1))  # a repeated row: ringed
    tables, records = cones.table(tmp_path, rows, header)
    fig = plot_errors_by_distance(records, benchmark_cones(records, tables=tables))
    axes = np.array(fig.axes).reshape(2, 2)
    assert axes[0, 0].get_title().startswith("Cam: mean |error|")
    assert axes[1, 1].get_title().startswith("Lidar: bias")
    labels = axes[0, 0].get_legend_handles_labels()[1]
    assert "Cam (n=9)" in labels and "repeated row" in labels
    assert any(label.startswith("least-squares fit") for label in labels)
    close(fig)


def test_top_view_marks_a_mirrored_axis(cones, tmp_path, rng):
    lines = cones.clean_rows(rng)
    cells = lines[3].split(",")
    cells[5] = f"{-float(cells[5]):.2f}"
    lines[3] = ",".join(cells)
    tables, records = cones.table(tmp_path, lines)
    fig = plot_top_view(records, benchmark_cones(records, tables=tables))
    (ax,) = fig.axes
    labels = ax.get_legend_handles_labels()[1]
    assert labels[:1] == ["truth (tape)"] and "Cam: mirrored axis" in labels
    assert ax.get_title() == "t.csv: truth and measurements"
    close(fig)


def test_top_view_needs_coordinates(tmp_path):
    path = tmp_path / "b.tsv"
    path.write_text("True Distance\tError (Calculated - True)\n2\t0.2\n3\t0.3\n")
    tables, records = read_cone_tables([path])
    assert plot_top_view(records, benchmark_cones(records, tables=tables)) is None
