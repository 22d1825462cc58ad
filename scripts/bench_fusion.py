#!/usr/bin/env python3
"""Time fusion on a full KITTI sweep: projection + association + distance, with the frame's
label boxes, median over many runs; file reading timed separately. In the same run, the
Udacity-style baseline (one loop over the boxes, shrunk by 10 %, points enclosed by exactly
one box, nearest point) for the ratio.

    .venv/bin/python scripts/bench_fusion.py [--kitti ../shared/data/kitti_object] [--runs 50]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from lidarcam.datasets.kitti import KittiObject
from lidarcam.fusion.associate import fuse_boxes
from lidarcam.fusion.kitti import label_boxes

REPO = Path(__file__).resolve().parents[1]


def udacity_baseline(points_velo, boxes, P2, R0_rect, T_cam0_velo, shrink=0.1):
    """The Udacity SFND camera-LiDAR association, vectorised per box: project every point with
    P2 . R0_rect . Tr_velo_to_cam, keep the points inside exactly one shrunk box, distance =
    the nearest point's range."""
    R0 = np.eye(4)
    R0[:3, :3] = R0_rect
    M = P2 @ R0 @ T_cam0_velo
    pts = points_velo[points_velo[:, 0] > 0]  # in front of the car
    hom = np.hstack([pts[:, :3], np.ones((len(pts), 1))]) @ M.T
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
    fn()  # warm-up
    samples = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples) * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kitti", type=Path, default=REPO.parent / "shared/data/kitti_object")
    parser.add_argument("--frame", default="000001", help="a frame with a full sweep")
    parser.add_argument("--runs", type=int, default=50)
    args = parser.parse_args()
    ds = KittiObject(args.kitti)
    frame = args.frame

    def read():
        return ds.velodyne(frame), ds.calib(frame), ds.labels(frame)

    read_ms = timed(read, args.runs)
    points, calib, labels = read()
    boxes = label_boxes(labels)
    camera, _ = calib.camera(2, 1242, 375)
    T_cam2, T_ref = calib.T_cam_velo(2), calib.T_cam0rect_velo
    ours_ms = timed(lambda: fuse_boxes(points, boxes, camera, T_cam2, T_ref), args.runs)
    base_ms = timed(
        lambda: udacity_baseline(points, boxes, calib.P[2], calib.R0_rect, calib.T_cam0_velo),
        args.runs,
    )
    print(f"frame {frame}: {len(points)} points, {len(boxes)} boxes, {args.runs} runs (median)")
    print(f"  file reading (velodyne + calib + labels): {read_ms:7.2f} ms")
    print(f"  lidarcam fusion (project + associate + distance): {ours_ms:7.2f} ms")
    print(f"  Udacity baseline (shrunk boxes, per-box loop):   {base_ms:7.2f} ms")
    print(f"  ratio lidarcam / baseline: {ours_ms / base_ms:.2f}")


if __name__ == "__main__":
    main()
