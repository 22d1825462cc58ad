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

The names load on first use (:pep:`562`): the ``lidarcam`` parser imports this package
(``lidarcam bench ...``), and ``lidarcam --help`` must not pay for OpenCV or matplotlib.
"""

from __future__ import annotations

from lidarcam.lazy import lazy_exports

# public name -> the module (of this package) that defines it
_WHERE = {
    "camera_range_summary": "camera_vs_lidar",
    "dense_check": "camera_vs_lidar",
    "grouped_camera_summary": "camera_vs_lidar",
    "run_mono_bench": "camera_vs_lidar",
    "run_stereo_bench": "camera_vs_lidar",
    "FINDING_KINDS": "cone_findings",
    "find_problems": "cone_findings",
    "plot_errors_by_distance": "cone_plots",
    "plot_top_view": "cone_plots",
    "ConeBenchSettings": "cone_settings",
    "range_error_statistics": "cone_stats",
    "sensor_summary": "cone_stats",
    "benchmark_cones": "cones",
    "run_cone_bench": "cones",
    "EVAL_CLASSES": "kitti",
    "KittiBenchSettings": "kitti",
    "error_figure": "kitti",
    "has_3d_truth": "kitti",
    "points_in_label_box": "kitti",
    "rows_to_csv": "kitti",
    "run_kitti_bench": "kitti",
    "write_bench_outputs": "kitti",
    "format_calibration": "kitti_sigma",
    "reliability_summary": "kitti_sigma",
    "sigma_calibration": "kitti_sigma",
    "sigma_figure": "kitti_sigma",
    "DISTANCE_BINS_M": "summary",
    "bin_label": "summary",
    "bins_from_edges": "summary",
    "error_statistics": "summary",
    "grouped_statistics": "summary",
    "in_bin": "summary",
    "range_error_summary": "summary",
    "row_values": "summary",
}

__all__ = sorted(_WHERE)

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
