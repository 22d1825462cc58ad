#!/usr/bin/env python3
"""Time fusion on a full KITTI sweep: projection + association + distance, with the frame's
label boxes, median over many runs; file reading timed separately. In the same run, the
Udacity-style baseline (one loop over the boxes, shrunk by 10 %, points enclosed by exactly
one box, nearest point) for the ratio.

    .venv/bin/python scripts/bench_fusion.py [--kitti ../shared/data/kitti_object] [--runs 50]
        [--stages]

``--stages`` adds a table of the CPU time of each stage of the fusion (projection, ground,
clustering, ...). Small matrix products cost ~3x more CPU with a 2-thread OpenBLAS than with
one; prefix ``OPENBLAS_NUM_THREADS=1`` to time both codes single-threaded (the variable must
be set before numpy is imported, so it is not an option of this script).
"""

from __future__ import annotations

import argparse
import collections
import os
import statistics
import time
from pathlib import Path

import numpy as np

from lidarcam.datasets.kitti import KittiObject
from lidarcam.fusion import fuse_boxes, label_boxes

REPO = Path(__file__).resolve().parents[1]


def udacity_baseline(points_velo, boxes, P2, R0_rect, T_cam0_velo, shrink=0.1, contiguous=True):
    """The Udacity SFND camera-LiDAR association, vectorised per box: project every point with
    P2 . R0_rect . Tr_velo_to_cam, keep the points inside exactly one shrunk box, distance =
    the nearest point's range. ``contiguous=False`` multiplies by the transposed view ``M.T``
    (on this machine's numpy ~90x slower than by a contiguous copy): the baseline as first
    written, kept to show the difference."""
    R0 = np.eye(4)
    R0[:3, :3] = R0_rect
    M = P2 @ R0 @ T_cam0_velo
    pts = points_velo[points_velo[:, 0] > 0]  # in front of the car
    M_T = np.ascontiguousarray(M.T) if contiguous else M.T
    hom = np.hstack([pts[:, :3], np.ones((len(pts), 1))]) @ M_T
    uv = hom[:, :2] / hom[:, 2:3]
    inside = np.zeros((len(boxes), len(pts)), dtype=bool)
    for k, b in enumerate(boxes):
        x1, y1, x2, y2 = b.box_xyxy
        w, h = x2 - x1, y2 - y1
        inside[k] = (
            (uv[:, 0] >= x1 + shrink * w)
            & (uv[:, 0] <= x2 - shrink * w)
            & (uv[:, 1] >= y1 + shrink * h)
            & (uv[:, 1] <= y2 - shrink * h)
        )
    single = inside.sum(axis=0) == 1
    distances = []
    for k in range(len(boxes)):
        sel = inside[k] & single
        distances.append(float(np.linalg.norm(pts[sel, :3], axis=1).min()) if sel.any() else None)
    return distances


def timed(fn, runs):
    """(median wall ms, median CPU ms) over ``runs`` calls after one warm-up."""
    fn()
    wall, cpu = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall) * 1000, statistics.median(cpu) * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kitti", type=Path, default=REPO.parent / "shared/data/kitti_object")
    parser.add_argument(
        "--frames",
        nargs="+",
        default=None,
        help="frames (default: every labelled frame with a full sweep, i.e. points behind "
        "the car too)",
    )
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument(
        "--model", default=None, help="also time detection + fusion with this detector ('default')"
    )
    parser.add_argument(
        "--stages", action="store_true", help="also a table of CPU ms per fusion stage"
    )
    args = parser.parse_args()
    ds = KittiObject(args.kitti)
    if args.frames is None:
        args.frames = [
            f
            for f in ds.frames()
            if ds.has("label_2", f) and ds.has("velodyne", f) and (ds.velodyne(f)[:, 0] < 0).any()
        ]
    detector = None
    if args.model:
        from lidarcam.detectors import load_detector

        detector = load_detector(args.model)
        print(f"{detector!r}, tiles run: {detector.batch_mode}")
    print(
        f"{args.runs} runs per number ({max(10, args.runs // 3)} for detect+fuse), median; "
        f"wall ms (CPU ms: process time, all threads); load average {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores"
    )
    print(
        f"{'frame':7s} {'points':>7s} {'boxes':>5s} {'read':>15s} {'lidarcam':>15s} "
        f"{'Udacity':>15s} {'ratio':>5s} {'Udacity M.T':>15s} {'ratio':>5s}"
        + (f" {'detect+fuse':>15s}" if detector else "")
    )
    for frame in args.frames:
        print(bench_frame(ds, frame, args.runs, detector))
    if args.stages:
        print_stages(ds, args.frames, args.runs)


# The stages of fuse_boxes, by the functions it calls (looked up in its module at call time;
# names it does not use are skipped, so the table also times earlier versions of the module).
STAGES = {
    "project": ("project_with_beyond", "project_valid"),
    "ground": ("fit_ground_plane", "ground_mask"),
    "cluster": ("range_adaptive_clusters",),
    "frusta": ("box_frustum",),
    "assign": ("assign_clusters",),
    "border": ("extend_past_border", "beyond_border_points"),
    "shape": ("object_box", "heading_spread_valid"),
    "sigma": ("object_sigmas",),
}


def print_stages(ds, frames, runs) -> None:
    """Median CPU ms per frame of each stage of fuse_boxes (a call inside another timed call,
    e.g. the clustering inside the border following, counts for the outer one); ``other`` is
    the rest of fuse_boxes (box checks, transforms, candidates, diagnostics, flags)."""
    import lidarcam.fusion.associate as associate

    spent = collections.Counter()
    depth = [0]

    def timed_stage(stage, fn):
        def wrapper(*args, **kwargs):
            depth[0] += 1
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    spent[stage] += time.process_time() - start

        return wrapper

    originals = {}
    for stage, names in STAGES.items():
        for name in names:
            if not hasattr(associate, name):
                continue
            originals[name] = getattr(associate, name)
            setattr(associate, name, timed_stage(stage, originals[name]))
    print(f"\nCPU ms per stage, median of {runs} runs")
    print(f"{'frame':7s} {'total':>6s} " + " ".join(f"{s:>7s}" for s in [*STAGES, "other"]))
    try:
        for frame in frames:
            points, calib, labels = ds.velodyne(frame), ds.calib(frame), ds.labels(frame)
            boxes = label_boxes(labels)
            height, width = ds.image(frame).shape[:2]
            camera, _ = calib.camera(2, width, height)
            call = (points, boxes, camera, calib.T_cam_velo(2), calib.T_cam0rect_velo)
            fuse_boxes(*call)
            per_run = []
            for _ in range(runs):
                spent.clear()
                start = time.process_time()
                fuse_boxes(*call)
                total = time.process_time() - start
                per_run.append((total, {s: spent[s] for s in STAGES}))
            total = statistics.median(t for t, _ in per_run)
            cells = {s: statistics.median(d[s] for _, d in per_run) for s in STAGES}
            cells["other"] = statistics.median(t - sum(d.values()) for t, d in per_run)
            print(
                f"{frame:7s} {total * 1000:6.2f} "
                + " ".join(f"{cells[s] * 1000:7.2f}" for s in [*STAGES, "other"])
            )
    finally:
        for name, fn in originals.items():
            setattr(associate, name, fn)


def bench_frame(ds, frame, runs, detector) -> str:
    """One line of the table for one frame."""
    read_t = timed(lambda: (ds.velodyne(frame), ds.calib(frame), ds.labels(frame)), runs)
    points, calib, labels = ds.velodyne(frame), ds.calib(frame), ds.labels(frame)
    boxes = label_boxes(labels)
    height, width = ds.image(frame).shape[:2]
    camera, _ = calib.camera(2, width, height)
    T_cam2, T_ref = calib.T_cam_velo(2), calib.T_cam0rect_velo
    ours = timed(lambda: fuse_boxes(points, boxes, camera, T_cam2, T_ref), runs)
    base = timed(
        lambda: udacity_baseline(points, boxes, calib.P[2], calib.R0_rect, calib.T_cam0_velo),
        runs,
    )
    strided = timed(
        lambda: udacity_baseline(
            points, boxes, calib.P[2], calib.R0_rect, calib.T_cam0_velo, contiguous=False
        ),
        runs,
    )
    line = (
        f"{frame:7s} {len(points):7d} {len(boxes):5d} {read_t[0]:7.1f} ({read_t[1]:5.1f})"
        f" {ours[0]:7.1f} ({ours[1]:5.1f}) {base[0]:7.1f} ({base[1]:5.1f})"
        f" {ours[0] / base[0]:5.2f} {strided[0]:7.1f} ({strided[1]:5.1f})"
        f" {ours[0] / strided[0]:5.2f}"
    )
    if detector is not None:
        image = ds.image(frame)
        both = timed(
            lambda: fuse_boxes(points, detector(image), camera, T_cam2, T_ref), max(10, runs // 3)
        )
        line += f" {both[0]:7.1f} ({both[1]:5.1f})"
    return line


if __name__ == "__main__":
    main()
