#!/usr/bin/env python
"""Benchmark camera-only range (lidarcam.fusion.camera_range) on the KITTI data in ../shared.

Two parts (lidarcam.bench.camera_vs_lidar):

* mono: the labelled frames of ``kitti_object/training``; label boxes as input (classes Car,
  Van, Pedestrian, Cyclist, occlusion <= 1); errors against ``nearest_surface_distance_m()``
  and ``center_m`` of the labels, per class and per distance bin, for "ground", "height" and
  "auto".
* stereo: ``kitti_stereo/training`` frame 000000 (no labels). Boxes are hand-picked (listed
  in ``STEREO_BOXES`` below, read off the image, independent of the LiDAR); each box's stereo
  estimate is compared with the LiDAR points in the same box core (median depth and near
  range of the LiDAR foreground cluster). Plus the dense check: stereo depth at every LiDAR
  point projected into image_2, by distance bin; SGBM runtime per frame.

Usage::

    .venv/bin/python scripts/bench_camera_range.py --out out/camera_range

Writes ``camera_range_report.json`` (the summaries in the schema of ``lidarcam bench kitti``:
``share_without_estimate``, bins ``"0-10"`` ... ``"40+"``) and PNG figures into ``--out``;
prints the tables.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from lidarcam.bench.camera_vs_lidar import run_mono_bench, run_stereo_bench
from lidarcam.fusion.camera_range import MonoSettings, StereoSettings
from lidarcam.io import to_serialisable, write_json

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"

# Hand-picked boxes of kitti_stereo/training/image_2/000000.png (pixels x1 y1 x2 y2), read
# off a 1.5x zoom of the image; they do not depend on the LiDAR.
STEREO_BOXES = (
    ("car_left_of_road", "Car", (472, 181, 541, 235)),
    ("motorhome_far", "Van", (628, 148, 665, 193)),
    ("car_teal_partly_hidden", "Car", (650, 179, 681, 211)),
    ("car_dark_behind_red", "Car", (672, 179, 713, 225)),
    ("car_red", "Car", (687, 180, 770, 253)),
    ("car_dark_hatchback", "Car", (735, 185, 907, 308)),
    ("car_blue_estate_cut_by_border", "Car", (825, 193, 1241, 374)),
)


def print_mono(report: dict) -> None:
    print("\nMONO (label boxes; |distance error| m; centre error m)")
    header = f"{'method':7} {'group':12} {'n':>3} {'no est':>6} {'med':>6} {'p90':>6} {'bias':>6}"
    print(header + f" {'centre':>6} {'unrel':>6}")
    for m, res in report["methods"].items():
        groups = (
            [("all", res["all"])]
            + list(res["by_class"].items())
            + list(res["by_distance"].items())
            + [("reliable", res["reliable_only"])]
        )
        for name, s in groups:
            if not s.get("n"):
                print(f"{m:7} {name:12} {0:3d}")
                continue

            def f(key, s=s):
                v = s.get(key)
                return f"{v:6.2f}" if v is not None else "     -"

            print(
                f"{m:7} {name:12} {s['n']:3d} {s['share_without_estimate']:6.0%} "
                f"{f('median_abs_distance_error_m')} {f('p90_abs_distance_error_m')} "
                f"{f('median_distance_error_m')} "
                f"{f('median_center_error_m')} {f('share_unreliable')}"
            )


def print_stereo(report: dict) -> None:
    print(
        f"\nSTEREO frame {report['frame']} ({report['lidar_points_in_image']} LiDAR points "
        "in image_2)"
    )
    for key, v in report["variants"].items():
        print(
            f"\n[{key}] disparity {v['disparity_s']:.3f} s (runs "
            f"{', '.join(f'{t:.3f}' for t in v['disparity_s_all'])}; "
            f"CPU {v['disparity_cpu_s']:.3f} s),"
            f" boxes {v['boxes_s'] * 1000:.1f} ms, valid {v['valid_share']:.0%}, median "
            f"|stereo - LiDAR median depth| {v['median_abs_depth_minus_lidar_median_m']:.2f} m,"
            f" |stereo - fusion distance| {v['median_abs_distance_minus_fusion_m']:.2f} m"
        )
        print(
            f"  {'box':31} {'st_depth':>8} {'li_med':>7} {'li_clu':>7} {'st-li':>6} "
            f"{'st_dist':>7} {'li_near':>7} {'d-d':>6} {'fusion':>7} {'st-fu':>6} {'px':>6} "
            f"{'rel':>4}"
        )
        for r in v["boxes"]:
            li = r["lidar"]

            def g(x):
                return f"{x:7.2f}" if x is not None else "      -"

            print(
                f"  {r['name']:31} {g(r['depth_m'])} {g(li.get('median_depth_m'))} "
                f"{g(li.get('cluster_median_depth_m'))} "
                f"{g(r.get('depth_minus_lidar_median_m'))} {g(r['distance_m'])} "
                f"{g(li.get('cluster_near_range_m'))} {g(r.get('distance_minus_lidar_near_m'))}"
                f" {g((li.get('fusion') or {}).get('distance_m'))}"
                f" {g(r.get('distance_minus_fusion_m'))}"
                f" {r['n_pixels']:6d} {'y' if r['reliable'] else 'n':>4}"
            )
        print(
            f"  dense: {'bin':8} {'n':>6} {'cover':>6} {'med|dz|':>8} {'p90|dz|':>8} "
            f"{'med dz':>7} {'med|dd|px':>9} {'med dd px':>9}   (* = smooth regions only)"
        )
        rows = [(n, s) for n, s in v["dense"].items()]
        rows += [(n + "*", s) for n, s in v["dense_smooth_only"].items()]
        for name, s in rows:
            if s["median_abs_diff_m"] is None:
                print(f"         {name:8} {s['n_lidar_points']:6d}")
                continue
            print(
                f"         {name:8} {s['n_lidar_points']:6d} {s['share_with_stereo']:6.0%} "
                f"{s['median_abs_diff_m']:8.2f} {s['p90_abs_diff_m']:8.2f} "
                f"{s['median_diff_m']:7.2f} {s['median_abs_disparity_diff_px']:9.2f} "
                f"{s['median_disparity_diff_px']:9.2f}"
            )


def print_offset(report: dict) -> None:
    fo = report["fitted_offset"]
    print(f"\n[fitted disparity offset {fo['disparity_offset_px']:+.2f} px, IN-SAMPLE]")
    for b in fo["boxes"]:
        a, c = b["distance_minus_fusion_m"], b["depth_minus_lidar_median_m"]
        a = "-" if a is None else f"{a:+.2f}"
        c = "-" if c is None else f"{c:+.2f}"
        print(
            f"  {b['name']:31} distance {b['distance_m']:7.2f}  st-fusion {a}  "
            f"depth-LiDAR median {c}"
        )
    for name, s in fo["dense"].items():
        print(
            f"  dense {name:8} med|dz| {s['median_abs_diff_m']:.2f} p90 {s['p90_abs_diff_m']:.2f}"
            f" med dz {s['median_diff_m']:+.2f}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kitti-object", type=Path, default=SHARED / "kitti_object" / "training")
    parser.add_argument("--kitti-stereo", type=Path, default=SHARED / "kitti_stereo" / "training")
    parser.add_argument("--stereo-frame", default="000000")
    parser.add_argument("--out", type=Path, default=REPO / "out" / "camera_range")
    parser.add_argument("--max-occlusion", type=int, default=1)
    parser.add_argument("--ground-up", choices=("velo", "level"), default="velo")
    parser.add_argument("--repeat", type=int, default=3, help="SGBM timing runs (default 3)")
    parser.add_argument("--skip-mono", action="store_true")
    parser.add_argument("--skip-stereo", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict = {}
    if not args.skip_mono:
        report["mono"] = run_mono_bench(
            args.kitti_object, args.max_occlusion, MonoSettings(ground_up=args.ground_up), args.out
        )
        print_mono(report["mono"])
    if not args.skip_stereo:
        report["stereo"] = run_stereo_bench(
            args.kitti_stereo,
            args.stereo_frame,
            STEREO_BOXES,
            StereoSettings(),
            max(args.repeat, 1),
            args.out,
        )
        print_stereo(report["stereo"])
        print_offset(report["stereo"])
    path = write_json(args.out / "camera_range_report.json", to_serialisable(report))
    print(f"\nreport: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
