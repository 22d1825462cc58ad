"""``lidarcam bench kitti`` (range error against KITTI labels) and ``lidarcam bench cones``
(range error of each sensor against tape-measured cone tables)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.cli import (
    add_box_source,
    add_fusion_options,
    add_jobs_option,
    detector_spec_from_args,
    fusion_settings_from_args,
)

log = logging.getLogger(__name__)


def _bins(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--bins: expected comma-separated distances in metres, got {text!r}"
        ) from None


def add_bench_cones(subparsers) -> None:
    """Add the ``cones`` benchmark to the ``bench`` group's subparsers."""
    from lidarcam.bench.cone_settings import ConeBenchSettings

    d = ConeBenchSettings()
    p = subparsers.add_parser(
        "cones",
        help="camera vs LiDAR range error on tape-measured cone tables, with data checks",
        description=(
            "Read cone tables (wide: name, True x/y/Distance, <Sensor> x/y/Distance/Error; "
            "pairs: True Distance / Error (Calculated - True) side by side; or the canonical "
            "long CSV), recompute every range error, write OUT/summary.json, "
            "OUT/cones_long.csv, OUT/settings.json and PNG figures, and print a table."
        ),
    )
    p.add_argument("tables", nargs="+", metavar="TABLE", help="table files (tsv/csv/txt)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--sensor",
        default=None,
        metavar="NAME",
        help="sensor name for pairs tables, whose header names none (default: the file stem)",
    )
    p.add_argument(
        "--per-table",
        action="store_true",
        help="keep each table's sensors apart as '<sensor> (<file stem>)' (default: merge "
        "sensors of the same name across tables)",
    )
    p.add_argument(
        "--bins",
        type=_bins,
        default=d.bins_m,
        metavar="EDGES",
        help="true-distance bin edges in metres for by_distance, the last bin open-ended "
        f"(default: {','.join(f'{b:g}' for b in d.bins_m)})",
    )
    p.add_argument(
        "--error-tolerance",
        type=float,
        default=d.error_tolerance_m,
        metavar="M",
        help="table error column vs recomputed error agreement, metres "
        f"(default: {d.error_tolerance_m})",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``lidarcam bench cones``: run the benchmark, write its files, print the table."""
    from lidarcam.bench.cone_settings import ConeBenchSettings
    from lidarcam.bench.cones import format_table, run_cone_bench
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    try:
        settings = ConeBenchSettings(
            bins_m=args.bins,
            sensor_name=args.sensor,
            per_table=args.per_table,
            error_tolerance_m=args.error_tolerance,
            figures=not args.no_figures,
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from exc
    with output_folder(args.out) as tmp:  # OUT whole or not at all; the old one -> OUT.prev
        summary = run_cone_bench(args.tables, tmp, settings)
    print(format_table(summary))
    print(f"wrote {', '.join(summary['outputs'])} to {args.out}")
    return 0


def add_bench_kitti(subparsers) -> None:
    """Add the ``kitti`` benchmark to the ``bench`` group's subparsers."""
    from lidarcam.bench.kitti import KittiBenchSettings

    d = KittiBenchSettings()
    p = subparsers.add_parser(
        "kitti",
        help="LiDAR (and camera) range error against KITTI object labels",
        description="For every labelled object: ground truth = range from the cam0_rect "
        "origin to the nearest point of its 3-D box, and its centre; our "
        "estimate; the errors, per class and distance bin. A frame that cannot be read "
        "is listed with its reason and the rest still run (exit status 0: every frame "
        "scored, 1: some skipped, 2: none).",
    )
    p.add_argument("--kitti", type=Path, required=True, help="KITTI object folder")
    p.add_argument("--frames", nargs="+", default=None, help="frame ids (default: all)")
    add_box_source(p)
    add_fusion_options(p)
    add_jobs_option(p)
    p.add_argument(
        "--camera-range",
        choices=("mono", "stereo"),
        default=None,
        help="also estimate ranges from the camera alone and report them beside",
    )
    p.add_argument(
        "--min-points",
        type=int,
        default=d.min_points,
        help="score labels whose 3-D box holds at least this many points",
    )
    p.add_argument(
        "--max-occlusion",
        type=int,
        default=d.max_occlusion,
        help="score labels up to this KITTI occlusion level (0-3)",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run_bench_kitti)


def run_bench_kitti(args) -> int:
    """``lidarcam bench kitti``: run the benchmark, write its files, print the tables."""
    from lidarcam.bench.kitti import (
        KittiBenchSettings,
        format_table,
        run_kitti_bench,
        write_bench_outputs,
    )
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    if args.boxes not in (None, "labels"):
        raise ConfigError("bench kitti: --boxes must be 'labels' (or use --model)")
    detector = detector_spec_from_args(args)
    settings = KittiBenchSettings(
        max_occlusion=args.max_occlusion,
        min_points=args.min_points,
        fusion=fusion_settings_from_args(args),
    )
    camera_range = None
    if args.camera_range:
        from lidarcam.fusion.camera_range import kitti_camera_range_source

        camera_range = kitti_camera_range_source(args.camera_range)
    bench = run_kitti_bench(
        args.kitti,
        detector if detector is not None else "labels",
        args.frames,
        settings,
        camera_range,
        jobs=args.jobs,
    )
    with output_folder(args.out) as tmp:  # OUT whole or not at all; the old one -> OUT.prev
        paths = [args.out / Path(p).relative_to(tmp) for p in write_bench_outputs(bench, tmp)]
    summary = bench["summary"]
    print(
        f"{summary['n_evaluated']} scored objects of {summary['n_labels']} labels, "
        f"{len(summary['frames'])} frames"
    )
    for bad in summary["bad_frames"]:
        print(f"  skipped frame {bad['frame']}: {bad['reason']}")
    if "detection" in summary:
        det = summary["detection"]

        def fmt(v):
            return "-" if v is None else f"{v:.3f}"

        print(
            f"detection: recall {fmt(det['recall'])}, precision {fmt(det['precision'])} "
            f"(IoU 0.5; tp {det['tp']}, fp {det['fp']}, fn {det['fn']})"
        )
    print("LiDAR:")
    print(format_table(summary, "lidar"))
    if "sigma_calibration" in summary:
        from lidarcam.bench.kitti_sigma import format_calibration

        print(format_calibration(summary["sigma_calibration"]))
    if "camera" in summary:
        print(f"camera ({args.camera_range}):")
        print(format_table(summary, "camera"))
    print("wrote " + ", ".join(str(p) for p in paths))
    bad = summary["bad_frames"]
    if bad:  # listed above and in summary.json; the exit status says so too
        if not summary["frames"]:
            raise DataError(
                f"bench kitti: none of the {len(bad)} frames could be scored "
                f"(listed in {args.out / 'summary.json'})"
            )
        print(
            f"bench kitti: {len(bad)} of {len(bad) + len(summary['frames'])} frames skipped: "
            + ", ".join(b["frame"] for b in bad),
            file=sys.stderr,
        )
        return 1
    return 0
