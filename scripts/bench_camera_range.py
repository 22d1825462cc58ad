#!/usr/bin/env python
"""Benchmark camera-only range (lidarcam.fusion.camera_range) on the KITTI data in ../shared.

Two parts:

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

Writes ``camera_range_report.json`` (schema in the README section of the camera-range part)
and PNG figures into ``--out``; prints the tables.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from lidarcam.datasets.kitti import KittiObject
from lidarcam.fusion.camera_range import (
    MonoSettings,
    StereoSettings,
    class_size,
    foreground_cluster,
    mono_ranges,
    stereo_depth_m,
    stereo_disparity,
    stereo_ranges,
)
from lidarcam.io import to_serialisable, write_image, write_json
from lidarcam.projection import project_points

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
BINS_M = ((0.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, np.inf))
CLASSES = ("Car", "Van", "Pedestrian", "Cyclist")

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

log = logging.getLogger("bench_camera_range")


def bin_name(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g}m" if np.isfinite(hi) else f"{lo:g}m+"


def summarise(rows: list[dict]) -> dict:
    """n, share without estimate, |distance error| median/p90, signed median, centre error."""
    n = len(rows)
    est = [r for r in rows if r["distance_m"] is not None]
    out = {"n": n, "share_no_estimate": (n - len(est)) / n if n else None}
    if est:
        err = np.array([r["distance_m"] - r["gt_distance_m"] for r in est])
        cen = np.array([r["center_error_m"] for r in est])
        out.update(
            median_abs_error_m=float(np.median(np.abs(err))),
            p90_abs_error_m=float(np.percentile(np.abs(err), 90)),
            median_error_m=float(np.median(err)),
            median_relative_abs_error=float(
                np.median(np.abs(err) / np.array([r["gt_distance_m"] for r in est]))
            ),
            median_center_error_m=float(np.median(cen)),
            share_unreliable=float(np.mean([not r["reliable"] for r in est])),
        )
    return out


def grouped(rows: list[dict]) -> dict:
    out = {"all": summarise(rows), "by_class": {}, "by_bin": {}}
    for cls in CLASSES:
        sel = [r for r in rows if r["class"] == cls]
        if sel:
            out["by_class"][cls] = summarise(sel)
    for lo, hi in BINS_M:
        sel = [r for r in rows if lo <= r["gt_distance_m"] < hi]
        out["by_bin"][bin_name(lo, hi)] = summarise(sel)
    reliable = [r for r in rows if r["distance_m"] is not None and r["reliable"]]
    out["reliable_only"] = summarise(reliable) if reliable else {"n": 0}
    return out


def run_mono(root: Path, out_dir: Path, max_occlusion: int, base: MonoSettings) -> dict:
    import cv2

    kitti = KittiObject(root)
    methods = ("ground", "height", "auto")
    rows: dict[str, list[dict]] = {m: [] for m in methods}
    for frame in kitti.frames():
        calib, image = kitti.calib(frame), kitti.image(frame)
        labels = [
            lab
            for lab in kitti.labels(frame)
            if lab.type in CLASSES and 0 <= lab.occluded <= max_occlusion
        ]
        boxes = [lab.box_xyxy for lab in labels]
        names = [lab.type for lab in labels]
        size = (image.shape[1], image.shape[0])
        results = {
            m: mono_ranges(calib, size, boxes, names, replace(base, method=m)) for m in methods
        }
        canvas = image.copy()
        for i, lab in enumerate(labels):
            gt_d = lab.nearest_surface_distance_m()
            for m in methods:
                e = results[m][i]
                rows[m].append(
                    {
                        "frame": frame,
                        "class": lab.type,
                        "occluded": lab.occluded,
                        "truncated": lab.truncated,
                        "box_xyxy": list(lab.box_xyxy),
                        "gt_distance_m": gt_d,
                        "gt_center_m": lab.center_m,
                        "distance_m": e.distance_m,
                        "center_m": e.center_m,
                        "center_error_m": None
                        if e.center_m is None
                        else float(np.linalg.norm(e.center_m - lab.center_m)),
                        "reliable": e.reliable,
                        "method": e.method,
                        "sd_m": e.sd_m,
                        "note": e.note,
                    }
                )
            x1, y1, x2, y2 = (int(round(v)) for v in lab.box_xyxy)
            a = results["auto"][i]
            colour = (0, 220, 0) if a.reliable else (0, 140, 255)
            cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, 2)
            text = f"gt {gt_d:.1f} g {_fmt(results['ground'][i])} h {_fmt(results['height'][i])}"
            text += f" a {_fmt(a)}"
            _label(canvas, text, (x1, y1 - 4), colour)
        write_image(out_dir / f"mono_{frame}.png", canvas)
    return {
        "settings": base,
        "classes": CLASSES,
        "max_occlusion": max_occlusion,
        "bins_m": [bin_name(lo, hi) for lo, hi in BINS_M],
        "methods": {m: grouped(rows[m]) for m in methods},
        "objects": rows,
    }


def _fmt(e) -> str:
    return "-" if e.distance_m is None else f"{e.distance_m:.1f}"


def _label(image, text, org, colour):
    from lidarcam.figures import draw_label

    draw_label(image, text, (max(org[0], 0), org[1]), colour, scale=0.4)


def lidar_box_reference(proj, cam0_from_cam2_t, box, label, fy, settings: StereoSettings) -> dict:
    """LiDAR points in the same box core: plain median depth, and the foreground cluster's
    median depth and near range (cam0_rect), with the same clustering rule as stereo."""
    x1, y1, x2, y2 = box
    cx, cy = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
    hw = 0.5 * (x2 - x1) * settings.core_fraction[0]
    hh = 0.5 * (y2 - y1) * settings.core_fraction[1]
    u, v = proj.uv[:, 0], proj.uv[:, 1]
    sel = (np.abs(u - cx) <= hw) & (np.abs(v - cy) <= hh)
    pts = proj.points_cam[sel] - cam0_from_cam2_t
    if pts.shape[0] == 0:
        return {"n_points": 0}
    size = class_size(label, settings.class_sizes)
    prior = fy * size.height_m / (y2 - y1) if size is not None and y2 < 373 else None
    fg = foreground_cluster(
        pts[:, 2], settings.log_bin, settings.min_cluster_share, prior, settings.cluster_rule
    )
    ranges = np.linalg.norm(pts[fg], axis=1)
    return {
        "n_points": int(pts.shape[0]),
        "median_depth_m": float(np.median(pts[:, 2])),
        "cluster_points": int(fg.sum()),
        "cluster_median_depth_m": float(np.median(pts[fg, 2])),
        "cluster_near_range_m": float(np.percentile(ranges, settings.near_percentile)),
    }


def lidar_fusion_reference(kitti, frame, boxes, labels) -> list[dict | None]:
    """The LiDAR fusion estimate (lidarcam.fusion.kitti.fuse_kitti_frame, default settings)
    for the same boxes: distance_m, center_m, reliable, reason; None entries if unavailable."""
    try:
        from lidarcam.fusion.kitti import fuse_kitti_frame
    except ImportError as exc:  # the fusion part is optional for this benchmark
        log.warning("LiDAR fusion not available (%s): no fusion reference", exc)
        return [None] * len(boxes)
    fused = fuse_kitti_frame(kitti, frame, [(*b, lab) for b, lab in zip(boxes, labels)])
    return [
        {
            "distance_m": o.distance_m,
            "center_m": o.center_m,
            "n_points": o.n_points,
            "reliable": o.reliable,
            "reason": o.reason,
        }
        for o in fused.result.objects
    ]


def dense_check(disparity, calib, proj, smooth_only: bool = False) -> dict:
    """Stereo depth at every projected LiDAR point vs the LiDAR depth, by LiDAR-depth bin.
    ``smooth_only``: only points whose 5x5 disparity neighbourhood is complete and spans
    less than 1 px (away from depth edges, where both sensors' occlusions differ)."""
    import cv2

    depth = stereo_depth_m(disparity, calib)
    h, w = depth.shape
    uv = np.round(proj.uv).astype(int)
    uv[:, 0] = np.clip(uv[:, 0], 0, w - 1)
    uv[:, 1] = np.clip(uv[:, 1], 0, h - 1)
    z_st = depth[uv[:, 1], uv[:, 0]].astype(np.float64)
    z_li = proj.depth
    if smooth_only:
        filled = np.nan_to_num(disparity, nan=-1000.0)
        kernel = np.ones((5, 5), np.uint8)
        spread = cv2.dilate(filled, kernel) - cv2.erode(filled, kernel)
        z_st = np.where(spread[uv[:, 1], uv[:, 0]] < 1.0, z_st, np.nan)
    fb = float(calib.P[2][0, 0]) * calib.stereo_baseline_m
    out = {}
    for lo, hi in BINS_M:
        in_bin = (z_li >= lo) & (z_li < hi)
        ok = in_bin & np.isfinite(z_st)
        diff = z_st[ok] - z_li[ok]
        ddisp = fb / z_st[ok] - fb / z_li[ok]
        out[bin_name(lo, hi)] = {
            "n_lidar_points": int(in_bin.sum()),
            "share_with_stereo": float(ok.sum() / max(in_bin.sum(), 1)),
            "median_abs_diff_m": float(np.median(np.abs(diff))) if ok.any() else None,
            "p90_abs_diff_m": float(np.percentile(np.abs(diff), 90)) if ok.any() else None,
            "median_diff_m": float(np.median(diff)) if ok.any() else None,
            "median_abs_diff_rel": float(np.median(np.abs(diff) / z_li[ok])) if ok.any() else None,
            "median_disparity_diff_px": float(np.median(ddisp)) if ok.any() else None,
            "median_abs_disparity_diff_px": float(np.median(np.abs(ddisp))) if ok.any() else None,
        }
    return out


def run_stereo(root: Path, frame: str, out_dir: Path, base: StereoSettings, repeat: int) -> dict:
    import cv2

    kitti = KittiObject(root)
    calib = kitti.calib(frame)
    left, right = kitti.image(frame, 2), kitti.image(frame, 3)
    camera, T_cam2_cam0 = calib.camera(2, left.shape[1], left.shape[0])
    t_cam0_in_cam2 = T_cam2_cam0[:3, 3]
    proj = project_points(kitti.velodyne(frame)[:, :3], calib.T_cam_velo(2), camera)
    variants = {
        "default": base,
        "block7": replace(base, block_size=7),
        "wls": replace(base, wls=True),
        "grey_sgbm": replace(base, grayscale=True, mode="sgbm"),
        "rule_nearest": replace(base, cluster_rule="nearest"),
        "rule_largest": replace(base, cluster_rule="largest"),
        "num_disp_192": replace(base, num_disparities=192),
    }
    out: dict = {"frame": frame, "variants": {}}
    names = [b[0] for b in STEREO_BOXES]
    boxes = np.array([b[2] for b in STEREO_BOXES], dtype=np.float64)
    labels = [b[1] for b in STEREO_BOXES]
    refs = [
        lidar_box_reference(proj, t_cam0_in_cam2, b, lab, camera.K[1, 1], base)
        for b, lab in zip(boxes, labels)
    ]
    fusion = lidar_fusion_reference(kitti, frame, boxes, labels)
    for ref, fused in zip(refs, fusion):
        ref["fusion"] = fused
    for key, settings in variants.items():
        times, cpu = [], []
        for _ in range(repeat if key == "default" else 1):
            start, start_cpu = time.perf_counter(), time.process_time()
            disparity = stereo_disparity(left, right, settings)
            times.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
        start = time.perf_counter()
        estimates = stereo_ranges(disparity, calib, boxes, labels, settings)
        box_time = time.perf_counter() - start
        per_box = []
        for name, label, box, est, ref in zip(names, labels, boxes, estimates, refs):
            row = {"name": name, "class": label, "box_xyxy": box, **est.to_dict(), "lidar": ref}
            if est.distance_m is not None and ref.get("n_points", 0):
                row["depth_minus_lidar_median_m"] = est.depth_m - ref["median_depth_m"]
                row["depth_minus_lidar_cluster_m"] = est.depth_m - ref["cluster_median_depth_m"]
                row["distance_minus_lidar_near_m"] = est.distance_m - ref["cluster_near_range_m"]
            fused = ref.get("fusion") or {}
            if est.distance_m is not None and fused.get("distance_m") is not None:
                row["distance_minus_fusion_m"] = est.distance_m - fused["distance_m"]
                row["center_minus_fusion_m"] = float(
                    np.linalg.norm(np.asarray(est.center_m) - np.asarray(fused["center_m"]))
                )
            per_box.append(row)
        diffs = [
            abs(r["depth_minus_lidar_median_m"])
            for r in per_box
            if "lidar" in r and "depth_minus_lidar_median_m" in r
        ]
        fdiffs = [
            abs(r["distance_minus_fusion_m"]) for r in per_box if "distance_minus_fusion_m" in r
        ]
        out["variants"][key] = {
            "median_abs_distance_minus_fusion_m": float(np.median(fdiffs)) if fdiffs else None,
            "settings": settings,
            "disparity_s": float(np.median(times)),
            "disparity_s_all": times,
            "disparity_cpu_s": float(np.median(cpu)),
            "boxes_s": box_time,
            "valid_share": float(np.isfinite(disparity).mean()),
            "boxes": per_box,
            "median_abs_depth_minus_lidar_median_m": float(np.median(diffs)) if diffs else None,
            "dense": dense_check(disparity, calib, proj),
            "dense_smooth_only": dense_check(disparity, calib, proj, smooth_only=True),
        }
        if key == "default":
            save_stereo_figures(out_dir, left, disparity, calib, proj, per_box)
    # a constant disparity offset fitted on this same frame (in-sample: optimistic), from the
    # default run's dense check over 10-40 m
    dense = out["variants"]["default"]["dense"]
    offsets = [dense[b]["median_disparity_diff_px"] for b in ("10-20m", "20-40m")]
    fitted = -float(np.mean(offsets))
    settings = replace(base, disparity_offset_px=round(fitted, 2))
    disparity = stereo_disparity(left, right, settings)
    estimates = stereo_ranges(disparity, calib, boxes, labels, settings)
    out["fitted_offset"] = {
        "disparity_offset_px": settings.disparity_offset_px,
        "note": "fitted on this frame's LiDAR (in-sample); shows what a rig bias costs",
        "boxes": [_offset_row(n, e, r) for n, e, r in zip(names, estimates, refs)],
        "dense": dense_check(disparity, calib, proj),
    }
    out["lidar_points_in_image"] = len(proj)
    out["opencv_threads"] = cv2.getNumThreads()
    out["load_average_1min"] = os.getloadavg()[0]
    return out


def _offset_row(name, est, ref) -> dict:
    fused = ref.get("fusion") or {}
    row = {"name": name, "distance_m": est.distance_m, "depth_m": est.depth_m}
    row["distance_minus_fusion_m"] = None
    row["depth_minus_lidar_median_m"] = None
    if est.distance_m is not None and fused.get("distance_m") is not None:
        row["distance_minus_fusion_m"] = est.distance_m - fused["distance_m"]
    if est.depth_m is not None and ref.get("n_points"):
        row["depth_minus_lidar_median_m"] = est.depth_m - ref["median_depth_m"]
    return row


def save_stereo_figures(out_dir, left, disparity, calib, proj, per_box) -> None:
    import cv2

    from lidarcam.figures import pyplot
    from lidarcam.io import save_figure

    plt = pyplot()
    vmax = float(np.nanpercentile(disparity, 99))
    x0, y0 = 440, 140  # zoom on the parked cars
    fig, axes = plt.subplots(4, 1, figsize=(13, 16), gridspec_kw={"hspace": 0.12})
    panels = (
        (axes[0], cv2.cvtColor(left, cv2.COLOR_BGR2RGB), None, False),
        (axes[1], disparity, "turbo", False),
        (axes[2], cv2.cvtColor(left[y0:, x0:], cv2.COLOR_BGR2RGB), None, True),
        (axes[3], disparity[y0:, x0:], "turbo", True),
    )
    for ax, img, cmap, zoom in panels:
        extent = None
        if zoom:
            extent = (x0 - 0.5, left.shape[1] - 0.5, left.shape[0] - 0.5, y0 - 0.5)
        shown = ax.imshow(
            img,
            cmap=cmap,
            vmin=0 if cmap else None,
            vmax=vmax if cmap else None,
            extent=extent,
            interpolation="nearest",
        )
        if cmap:
            fig.colorbar(shown, ax=ax, fraction=0.02, label="disparity px (white: invalid)")
        for row in per_box:
            x1, y1, x2, y2 = row["box_xyxy"]
            ax.add_patch(plt.Rectangle((x1, y1), x2 - x1, y2 - y1, fill=False, color="w", lw=1.2))
            if zoom:
                lid = row["lidar"].get("median_depth_m")
                st = row["depth_m"]
                text = (f"st {st:.1f}" if st is not None else "st -") + (
                    f" / li {lid:.1f}" if lid is not None else " / li -"
                )
                ax.text(
                    x1 + 2,
                    y1 + 8,
                    text,
                    color="yellow",
                    fontsize=7,
                    bbox={"facecolor": "black", "alpha": 0.6, "pad": 1},
                )
    axes[0].set_title("image_2, hand-picked boxes")
    axes[1].set_title("SGBM disparity (default StereoSettings)")
    axes[2].set_title("zoom: stereo median depth / LiDAR median depth in the box core (m)")
    axes[3].set_title("zoom: disparity")
    save_figure(fig, out_dir / "stereo_disparity_boxes.png")

    depth = stereo_depth_m(disparity, calib)
    uv = np.clip(np.round(proj.uv).astype(int), 0, [depth.shape[1] - 1, depth.shape[0] - 1])
    z_st = depth[uv[:, 1], uv[:, 0]]
    ok = np.isfinite(z_st)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.scatter(proj.depth[ok], z_st[ok], s=1, alpha=0.3)
    top = float(np.percentile(proj.depth, 99))
    ax.plot([0, top], [0, top], "k--", lw=1)
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.set_xlabel("LiDAR depth (m, cam2_rect z)")
    ax.set_ylabel("stereo depth at the same pixel (m)")
    ax.set_title("dense check, every LiDAR point in image_2")
    save_figure(fig, out_dir / "stereo_vs_lidar_dense.png")


def print_mono(report: dict) -> None:
    print("\nMONO (label boxes; |distance error| m; centre error m)")
    header = f"{'method':7} {'group':12} {'n':>3} {'no est':>6} {'med':>6} {'p90':>6} {'bias':>6}"
    print(header + f" {'centre':>6} {'unrel':>6}")
    for m, res in report["methods"].items():
        groups = (
            [("all", res["all"])]
            + list(res["by_class"].items())
            + list(res["by_bin"].items())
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
                f"{m:7} {name:12} {s['n']:3d} {s['share_no_estimate']:6.0%} "
                f"{f('median_abs_error_m')} {f('p90_abs_error_m')} {f('median_error_m')} "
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
        report["mono"] = run_mono(
            args.kitti_object, args.out, args.max_occlusion, MonoSettings(ground_up=args.ground_up)
        )
        print_mono(report["mono"])
    if not args.skip_stereo:
        report["stereo"] = run_stereo(
            args.kitti_stereo, args.stereo_frame, args.out, StereoSettings(), max(args.repeat, 1)
        )
        print_stereo(report["stereo"])
        print_offset(report["stereo"])
    path = write_json(args.out / "camera_range_report.json", to_serialisable(report))
    print(f"\nreport: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
