"""Camera-only range (:mod:`lidarcam.fusion.camera_range`) against KITTI ground truth.

Two parts:

* mono (:func:`run_mono_bench`): the labelled frames of a KITTI object folder, label boxes
  as input (classes Car, Van, Pedestrian, Cyclist up to an occlusion level); errors against
  ``nearest_surface_distance_m()`` and ``center_m`` of the labels, per class and per
  distance bin (:mod:`lidarcam.bench.summary`), for the methods "ground", "height", "auto".
* stereo (:func:`run_stereo_bench`): one frame of a KITTI stereo folder with given boxes
  (no labels needed); each box's stereo estimate is compared with the LiDAR points in the
  same box core (median depth, and the near range of the LiDAR foreground cluster) and with
  the LiDAR fusion estimate; plus the dense check: stereo depth at every LiDAR point
  projected into image_2, by distance bin; SGBM runtime per frame, for several variants of
  the stereo settings.

All positions are in ``cam0_rect``; distances in metres, disparities in pixels.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from lidarcam.bench.camera_vs_lidar_figures import draw_mono_frame, save_stereo_figures
from lidarcam.bench.kitti import EVAL_CLASSES
from lidarcam.bench.summary import (
    DISTANCE_BINS_M,
    bin_label,
    error_statistics,
    grouped_statistics,
    in_bin,
    range_error_summary,
    row_values,
)
from lidarcam.datasets.kitti import KittiObject
from lidarcam.fusion.camera_range import (
    MONO_METHODS,
    MonoSettings,
    StereoSettings,
    class_size,
    foreground_cluster,
    mono_ranges,
    stereo_depth_m,
    stereo_disparity,
    stereo_ranges,
)
from lidarcam.projection import project_points

# ---------------------------------------------------------------- mono against labels


def camera_range_summary(rows: Sequence[dict]) -> dict:
    """:func:`~lidarcam.bench.summary.range_error_summary` of per-object rows (share not
    rounded), plus ``median_distance_error_m`` (signed), ``median_relative_abs_distance_error``
    (|error| / true distance) and ``share_unreliable`` (of the estimated objects)."""
    error = row_values(rows, "distance_error_m")
    signed = error_statistics(error)
    relative = error_statistics(error / row_values(rows, "true_distance_m"))
    estimated = [r for r in rows if r["distance_m"] is not None]
    return {
        **range_error_summary(rows, share_decimals=None),
        "median_distance_error_m": signed["median_error_m"],
        "median_relative_abs_distance_error": relative["median_abs_error_m"],
        "share_unreliable": float(np.mean([not r["reliable"] for r in estimated]))
        if estimated
        else None,
    }


def grouped_camera_summary(rows: Sequence[dict]) -> dict:
    """:func:`camera_range_summary` over all rows, per class, per distance bin, and over the
    reliable estimates only (``reliable_only``)."""
    out = grouped_statistics(rows, camera_range_summary)
    reliable = [r for r in rows if r["distance_m"] is not None and r["reliable"]]
    out["reliable_only"] = camera_range_summary(reliable)
    return out


def mono_row(frame: str, label, estimate) -> dict:
    """One labelled object and one mono estimate (a ``CameraRangeEstimate``) as a row."""
    true_d = label.nearest_surface_distance_m()
    return {
        "frame": frame,
        "class": label.type,
        "occluded": label.occluded,
        "truncated": label.truncated,
        "box_xyxy": list(label.box_xyxy),
        "true_distance_m": true_d,
        "true_center_m": label.center_m,
        "distance_m": estimate.distance_m,
        "distance_error_m": None if estimate.distance_m is None else estimate.distance_m - true_d,
        "center_m": estimate.center_m,
        "center_error_m": None
        if estimate.center_m is None
        else float(np.linalg.norm(estimate.center_m - label.center_m)),
        "reliable": estimate.reliable,
        "method": estimate.method,
        "sd_m": estimate.sd_m,
        "note": estimate.note,
    }


def run_mono_bench(
    kitti_dir: str | os.PathLike,
    max_occlusion: int = 1,
    settings: MonoSettings | None = None,
    out_dir: str | os.PathLike | None = None,
    classes: Sequence[str] = EVAL_CLASSES,
) -> dict:
    """Mono camera ranges of every label box of a KITTI object folder against the labels.

    Args:
        kitti_dir: KITTI object folder (``training`` or its parent).
        max_occlusion: labels up to this KITTI occlusion level (0..3) are used.
        settings: mono settings; its ``method`` is replaced by each of ``MONO_METHODS``.
        out_dir: when given, ``mono_<frame>.png`` (boxes and the three estimates) per frame.
        classes: label classes used.

    Returns:
        ``settings``, ``classes``, ``max_occlusion``, ``bins_m`` (bin labels), ``methods``
        (per method: :func:`grouped_camera_summary`) and ``objects`` (per method: the rows).
    """
    from lidarcam.io import write_image

    settings = settings or MonoSettings()
    kitti = KittiObject(kitti_dir)
    rows: dict[str, list[dict]] = {m: [] for m in MONO_METHODS}
    for frame in kitti.frames():
        calib, image = kitti.calib(frame), kitti.image(frame)
        labels = [
            lab
            for lab in kitti.labels(frame)
            if lab.type in classes and 0 <= lab.occluded <= max_occlusion
        ]
        boxes = [lab.box_xyxy for lab in labels]
        size = (image.shape[1], image.shape[0])
        results = {
            m: mono_ranges(
                calib, size, boxes, [lab.type for lab in labels], replace(settings, method=m)
            )
            for m in MONO_METHODS
        }
        for i, lab in enumerate(labels):
            for m in MONO_METHODS:
                rows[m].append(mono_row(frame, lab, results[m][i]))
        if out_dir is not None:
            write_image(
                Path(out_dir) / f"mono_{frame}.png", draw_mono_frame(image, labels, results)
            )
    return {
        "settings": settings,
        "classes": tuple(classes),
        "max_occlusion": max_occlusion,
        "bins_m": [bin_label(lo, hi) for lo, hi in DISTANCE_BINS_M],
        "methods": {m: grouped_camera_summary(rows[m]) for m in MONO_METHODS},
        "objects": rows,
    }


# ---------------------------------------------------------------- stereo against LiDAR


def lidar_box_reference(proj, cam0_from_cam2_t, box, label, fy, settings: StereoSettings) -> dict:
    """LiDAR points in the same box core: plain median depth, and the foreground cluster's
    median depth and near range (cam0_rect), with the same clustering rule as stereo.

    Args:
        proj: the LiDAR sweep projected into image_2 (``uv`` (N, 2) px, ``points_cam`` (N, 3)
            cam2_rect metres).
        cam0_from_cam2_t: (3,) the cam0_rect origin in cam2_rect, metres.
        box: (x1, y1, x2, y2) pixels of image_2; label: its class; fy: focal length, px.
    """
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


def lidar_fusion_reference(kitti, frame, boxes, labels) -> list[dict]:
    """The LiDAR fusion estimate (:func:`lidarcam.fusion.kitti.fuse_kitti_frame`, default
    settings) for the same boxes: distance_m, center_m, n_points, reliable, reason."""
    from lidarcam.fusion.kitti import fuse_kitti_frame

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
    less than 1 px (away from depth edges, where both sensors' occlusions differ).
    Returns ``{bin_label: {n_lidar_points, share_with_stereo, median_abs_diff_m,
    p90_abs_diff_m, median_diff_m, median_abs_diff_rel, median_disparity_diff_px,
    median_abs_disparity_diff_px}}`` (differences: stereo - LiDAR).
    """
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
    z_st = np.where(np.isfinite(z_st), z_st, np.nan)  # no stereo depth: no estimate
    fb = float(calib.P[2][0, 0]) * calib.stereo_baseline_m
    out = {}
    for lo, hi in DISTANCE_BINS_M:
        sel = in_bin(z_li, lo, hi)
        st, li = z_st[sel], z_li[sel]
        diff = error_statistics(st - li)
        rel = error_statistics((st - li) / li)
        ddisp = error_statistics(fb / st - fb / li)
        out[bin_label(lo, hi)] = {
            "n_lidar_points": diff["n"],
            "share_with_stereo": float(diff["n_estimated"] / max(diff["n"], 1)),
            "median_abs_diff_m": diff["median_abs_error_m"],
            "p90_abs_diff_m": diff["p90_abs_error_m"],
            "median_diff_m": diff["median_error_m"],
            "median_abs_diff_rel": rel["median_abs_error_m"],
            "median_disparity_diff_px": ddisp["median_error_m"],
            "median_abs_disparity_diff_px": ddisp["median_abs_error_m"],
        }
    return out


def stereo_variants(base: StereoSettings) -> dict[str, StereoSettings]:
    """The stereo settings compared: the base and one change each."""
    return {
        "default": base,
        "block7": replace(base, block_size=7),
        "wls": replace(base, wls=True),
        "grey_sgbm": replace(base, grayscale=True, mode="sgbm"),
        "rule_nearest": replace(base, cluster_rule="nearest"),
        "rule_largest": replace(base, cluster_rule="largest"),
        "num_disp_192": replace(base, num_disparities=192),
    }


def stereo_box_row(name, label, box, est, ref) -> dict:
    """One box: its stereo estimate, its LiDAR reference and their differences (metres)."""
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
    return row


def offset_box_row(name, est, ref) -> dict:
    """One box under the fitted disparity offset: distance, depth and their differences."""
    fused = ref.get("fusion") or {}
    row = {"name": name, "distance_m": est.distance_m, "depth_m": est.depth_m}
    row["distance_minus_fusion_m"] = None
    row["depth_minus_lidar_median_m"] = None
    if est.distance_m is not None and fused.get("distance_m") is not None:
        row["distance_minus_fusion_m"] = est.distance_m - fused["distance_m"]
    if est.depth_m is not None and ref.get("n_points"):
        row["depth_minus_lidar_median_m"] = est.depth_m - ref["median_depth_m"]
    return row


def _median_abs(rows: Sequence[dict], key: str) -> float | None:
    return error_statistics([r[key] for r in rows if key in r])["median_abs_error_m"]


def _time_disparity(left, right, settings: StereoSettings, repeat: int):
    times, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        disparity = stereo_disparity(left, right, settings)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return disparity, times, cpu


def run_stereo_bench(
    kitti_dir: str | os.PathLike,
    frame: str,
    boxes: Sequence[tuple[str, str, tuple[float, float, float, float]]],
    settings: StereoSettings | None = None,
    repeat: int = 3,
    out_dir: str | os.PathLike | None = None,
    variants: dict[str, StereoSettings] | None = None,
) -> dict:
    """Stereo ranges of given boxes of one KITTI stereo frame against its LiDAR sweep.

    Args:
        kitti_dir: KITTI folder with image_2, image_3, velodyne and calib.
        boxes: ``(name, class, (x1, y1, x2, y2) pixels of image_2)`` per box.
        settings: the base stereo settings (see :func:`stereo_variants`).
        repeat: SGBM timing runs of the base settings (>= 1).
        out_dir: when given, the figures of the base run (disparity with the boxes, and the
            dense check scatter).
        variants: the settings compared with the base one (named ``"default"``); default:
            :func:`stereo_variants`.

    Returns:
        ``frame``, ``variants`` (per variant: timing, boxes, dense checks), ``fitted_offset``
        (a constant disparity offset fitted on this frame's LiDAR over 10-40 m: in-sample),
        ``lidar_points_in_image``, ``opencv_threads``, ``load_average_1min``.
    """
    import cv2

    base = settings or StereoSettings()
    kitti = KittiObject(kitti_dir)
    calib = kitti.calib(frame)
    left, right = kitti.image(frame, 2), kitti.image(frame, 3)
    camera, T_cam2_cam0 = calib.camera(2, left.shape[1], left.shape[0])
    proj = project_points(kitti.velodyne(frame)[:, :3], calib.T_cam_velo(2), camera)
    names = [b[0] for b in boxes]
    labels = [b[1] for b in boxes]
    boxes_xyxy = np.array([b[2] for b in boxes], dtype=np.float64)
    refs = [
        lidar_box_reference(proj, T_cam2_cam0[:3, 3], b, lab, camera.K[1, 1], base)
        for b, lab in zip(boxes_xyxy, labels)
    ]
    for ref, fused in zip(refs, lidar_fusion_reference(kitti, frame, boxes_xyxy, labels)):
        ref["fusion"] = fused
    out: dict = {"frame": frame, "variants": {}}
    variants = stereo_variants(base) if variants is None else {"default": base, **variants}
    for key, variant in variants.items():
        disparity, times, cpu = _time_disparity(
            left, right, variant, max(repeat, 1) if key == "default" else 1
        )
        start = time.perf_counter()
        estimates = stereo_ranges(disparity, calib, boxes_xyxy, labels, variant)
        box_time = time.perf_counter() - start
        per_box = [
            stereo_box_row(*args) for args in zip(names, labels, boxes_xyxy, estimates, refs)
        ]
        out["variants"][key] = {
            "median_abs_distance_minus_fusion_m": _median_abs(per_box, "distance_minus_fusion_m"),
            "settings": variant,
            "disparity_s": float(np.median(times)),
            "disparity_s_all": times,
            "disparity_cpu_s": float(np.median(cpu)),
            "boxes_s": box_time,
            "valid_share": float(np.isfinite(disparity).mean()),
            "boxes": per_box,
            "median_abs_depth_minus_lidar_median_m": _median_abs(
                per_box, "depth_minus_lidar_median_m"
            ),
            "dense": dense_check(disparity, calib, proj),
            "dense_smooth_only": dense_check(disparity, calib, proj, smooth_only=True),
        }
        if key == "default" and out_dir is not None:
            save_stereo_figures(Path(out_dir), left, disparity, calib, proj, per_box)
    dense = out["variants"]["default"]["dense"]
    offsets = [
        dense[bin_label(lo, hi)]["median_disparity_diff_px"] for lo, hi in ((10, 20), (20, 40))
    ]
    fitted = replace(base, disparity_offset_px=round(-float(np.mean(offsets)), 2))
    disparity = stereo_disparity(left, right, fitted)
    estimates = stereo_ranges(disparity, calib, boxes_xyxy, labels, fitted)
    out["fitted_offset"] = {
        "disparity_offset_px": fitted.disparity_offset_px,
        "note": "fitted on this frame's LiDAR (in-sample); shows what a rig bias costs",
        "boxes": [offset_box_row(n, e, r) for n, e, r in zip(names, estimates, refs)],
        "dense": dense_check(disparity, calib, proj),
    }
    out["lidar_points_in_image"] = len(proj)
    out["opencv_threads"] = cv2.getNumThreads()
    out["load_average_1min"] = os.getloadavg()[0]
    return out
