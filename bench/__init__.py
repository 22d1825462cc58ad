"""lidarcam.bench: range-error benchmarks against ground truth.

Public API::

    from lidarcam.bench import run_kitti_bench, write_bench_outputs, run_cone_bench

    bench = run_kitti_bench("kitti_object", boxes="labels")    # LiDAR vs KITTI labels
    write_bench_outputs(bench, "out/bench")                     # summary.json, objects.csv, PNG
    summary = run_cone_bench(["cones.tsv"], "out/cones")        # sensors vs tape-measured cones

    from lidarcam.bench import error_statistics, grouped_statistics, bin_label

One error summary (:mod:`lidarcam.bench.summary`) serves every benchmark: KITTI labels
(:mod:`~lidarcam.bench.kitti`), cone tables (:mod:`~lidarcam.bench.cones`, with
:mod:`~lidarcam.bench.cone_stats`, :mod:`~lidarcam.bench.cone_findings`,
:mod:`~lidarcam.bench.cone_plots`) and camera vs LiDAR
(:mod:`~lidarcam.bench.camera_vs_lidar`).
"""

from lidarcam.bench.camera_vs_lidar import (
    camera_range_summary,
    dense_check,
    grouped_camera_summary,
    run_mono_bench,
    run_stereo_bench,
)
from lidarcam.bench.cone_findings import FINDING_KINDS, find_problems
from lidarcam.bench.cone_plots import plot_errors_by_distance, plot_top_view
from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.bench.cone_stats import range_error_statistics, sensor_summary
from lidarcam.bench.cones import benchmark_cones, run_cone_bench
from lidarcam.bench.kitti import (
    EVAL_CLASSES,
    KittiBenchSettings,
    error_figure,
    points_in_label_box,
    rows_to_csv,
    run_kitti_bench,
    write_bench_outputs,
)
from lidarcam.bench.kitti_sigma import (
    format_calibration,
    reliability_summary,
    sigma_calibration,
    sigma_figure,
)
from lidarcam.bench.summary import (
    DISTANCE_BINS_M,
    bin_label,
    bins_from_edges,
    error_statistics,
    grouped_statistics,
    in_bin,
    range_error_summary,
    row_values,
)

__all__ = [
    "DISTANCE_BINS_M",
    "EVAL_CLASSES",
    "FINDING_KINDS",
    "ConeBenchSettings",
    "KittiBenchSettings",
    "benchmark_cones",
    "bin_label",
    "bins_from_edges",
    "camera_range_summary",
    "dense_check",
    "error_figure",
    "error_statistics",
    "find_problems",
    "format_calibration",
    "grouped_camera_summary",
    "grouped_statistics",
    "in_bin",
    "plot_errors_by_distance",
    "plot_top_view",
    "points_in_label_box",
    "range_error_statistics",
    "range_error_summary",
    "reliability_summary",
    "row_values",
    "rows_to_csv",
    "run_cone_bench",
    "run_kitti_bench",
    "run_mono_bench",
    "run_stereo_bench",
    "sensor_summary",
    "sigma_calibration",
    "sigma_figure",
    "write_bench_outputs",
]
