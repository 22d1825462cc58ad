"""``lidarcam bench kitti``: LiDAR (and camera) range error against KITTI labels.

Ground truth per labelled object: the range from the cam0_rect origin to the nearest point of
its 3-D box, and the box centre. A label carrying KITTI's "not set" 3-D values has no 3-D
truth: it is listed (``has_3d_truth`` false), not scored, and counted in ``n_no_3d_truth``.
A frame that cannot be read is listed with its reason and the others still run.
"""

from __future__ import annotations

import csv
import io
import logging
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from lidarcam.batch import run_batch
from lidarcam.bench.kitti_sigma import reliability_summary, sigma_calibration, sigma_figure
from lidarcam.bench.summary import DISTANCE_BINS_M, grouped_statistics, range_error_summary
from lidarcam.datasets.kitti import KittiLabel, KittiObject
from lidarcam.errors import DataError
from lidarcam.fusion.associate import FusionSettings
from lidarcam.fusion.kitti import fuse_kitti_frame
from lidarcam.geometry import transform_points

log = logging.getLogger(__name__)

EVAL_CLASSES = ("Car", "Van", "Pedestrian", "Cyclist")


@dataclass(frozen=True)
class KittiBenchSettings:
    """Which labels are scored and how.

    Attributes:
        classes: label classes scored.
        max_occlusion: labels more occluded than this (KITTI 0..3) are listed, not scored.
        min_points: labels whose 3-D box holds fewer LiDAR points are listed, not scored.
        fusion: the fusion settings.
    """

    classes: tuple[str, ...] = EVAL_CLASSES
    max_occlusion: int = 1
    min_points: int = 20
    fusion: FusionSettings = field(default_factory=FusionSettings)


def points_in_label_box(points_cam0rect: np.ndarray, label: KittiLabel) -> int:
    """Number of (N, 3) cam0_rect points inside a label's 3-D box."""
    c, s = np.cos(label.rotation_y), np.sin(label.rotation_y)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    local = (points_cam0rect - np.asarray(label.location)) @ R
    h, w, l = label.dimensions_hwl
    inside = (
        (np.abs(local[:, 0]) <= l / 2)
        & (np.abs(local[:, 2]) <= w / 2)
        & (local[:, 1] <= 0)
        & (local[:, 1] >= -h)
    )
    return int(inside.sum())


def has_3d_truth(label: KittiLabel) -> bool:
    """False when a (non-DontCare) label carries KITTI's "not set" 3-D values (devkit:
    location -1000 -1000 -1000, rotation_y -10, dimensions -1 -1 -1): a 2-D box only."""
    return not (
        all(v == -1000.0 for v in label.location)
        or label.rotation_y == -10.0
        or all(v == -1.0 for v in label.dimensions_hwl)
    )


def _object_row(frame: str, label: KittiLabel, n_gt: int, est, settings) -> dict:
    truth = has_3d_truth(label)
    gt_d = label.nearest_surface_distance_m() if truth else None
    gt_c = label.center_m if truth else None
    row = {
        "frame": frame,
        "class": label.type,
        "occluded": label.occluded,
        "truncated": label.truncated,
        "box_height_px": label.box_xyxy[3] - label.box_xyxy[1],
        "gt_points": n_gt,
        "has_3d_truth": truth,
        "true_distance_m": round(gt_d, 4) if truth else None,
        "true_center_m": [round(float(v), 4) for v in gt_c] if truth else None,
        "evaluated": bool(
            truth
            and label.type in settings.classes
            and label.occluded <= settings.max_occlusion
            and n_gt >= settings.min_points
        ),
        "n_points": None,
        "distance_m": None,
        "center_m": None,
        "reliable": None,
        "reason": None,
        "distance_sigma_m": None,
        "center_sigma_m": None,
        "distance_error_m": None,
        "center_error_m": None,
        "matched": est is not None,
    }
    if est is not None:
        row.update(
            n_points=est.n_points,
            reliable=est.reliable,
            reason=est.reason,
            distance_sigma_m=est.distance_sigma_m,
            center_sigma_m=est.center_sigma_m,
            distance_m=est.distance_m,
            center_m=est.center_m,
        )
        if est.distance_m is not None and truth:
            row["distance_error_m"] = round(est.distance_m - gt_d, 4)
        if est.center_m is not None and truth:
            row["center_error_m"] = round(float(np.linalg.norm(np.asarray(est.center_m) - gt_c)), 4)
    return row


def run_kitti_bench(
    kitti_dir,
    boxes="labels",
    frames=None,
    settings: KittiBenchSettings = KittiBenchSettings(),
    camera_range=None,
    progress: bool = True,
    jobs: int | None = 1,
) -> dict:
    """Benchmark LiDAR distances against the labels of a KITTI object folder.

    Args:
        boxes: ``"labels"`` or a detector (callable on a BGR image, returning detections with
            ``box_xyxy``, ``score``, ``label``); detections are matched to labels at IoU 0.5.
        frames: frame ids (default: every frame with a label file).
        camera_range: optional callable ``(dataset, frame, calib, image, boxes) -> estimates``
            adding camera-only errors beside the LiDAR ones.
        jobs: worker processes over the frames (:func:`lidarcam.batch.run_batch`; None = the
            CPU count); the results do not depend on it. Processes need ``boxes`` and
            ``camera_range`` to pickle (a detector as a ``DetectorSpec``), else the frames
            run in this process.
    Returns:
        ``{"summary": ..., "rows": [...]}``; rows are per labelled object.
    """
    dataset = KittiObject(kitti_dir)
    frames = frames or [f for f in dataset.frames() if dataset.has("label_2", f)]
    if not frames:
        raise DataError(f"{dataset.root}: no frames with labels (label_2/*.txt)")
    rows: list[dict] = []
    bad: list[dict] = []
    detection_counts = {"tp": 0, "fp": 0, "fn": 0}
    task = partial(
        _bench_frame_task,
        kitti_dir=str(dataset.root),
        boxes=boxes,
        settings=settings,
        camera_range=camera_range,
    )
    for result in run_batch(task, frames, jobs, "bench kitti", progress, "frame"):
        if not result.ok:  # any failure of a frame: listed with its reason, the rest go on
            log.warning("frame %s skipped: %s", result.item, result.error)
            bad.append({"frame": result.item, "reason": result.error})
            continue
        rows_f, counts = result.value
        rows.extend(rows_f)
        for k in detection_counts:
            detection_counts[k] += counts.get(k, 0)
    # With a detector, distance errors are over the labels it found (recall says the rest).
    scored = [r for r in rows if r["evaluated"] and (isinstance(boxes, str) or r["matched"])]
    summary = {
        "dataset": str(dataset.root),
        "boxes": "labels" if isinstance(boxes, str) else "detector",
        "frame_of_reference": "cam0_rect",
        "frames": [f for f in frames if f not in {b["frame"] for b in bad}],
        "bad_frames": bad,
        "settings": asdict(settings),
        "n_labels": len(rows),
        "n_no_3d_truth": sum(not r["has_3d_truth"] for r in rows),
        "n_evaluated": len(scored),
        "scored_on": "evaluated labels"
        if isinstance(boxes, str)
        else "evaluated labels the detector found (IoU >= 0.5)",
        "lidar": grouped_statistics(scored),
        **reliability_summary(scored),
        "sigma_calibration": sigma_calibration(scored),
    }
    if camera_range is not None:
        summary["camera"] = grouped_statistics(
            scored, lambda rows: range_error_summary(rows, "camera_")
        )
    if not isinstance(boxes, str):
        tp, fp, fn = (detection_counts[k] for k in ("tp", "fp", "fn"))
        summary["detection"] = {
            **detection_counts,
            "recall": tp / (tp + fn) if tp + fn else None,
            "precision": tp / (tp + fp) if tp + fp else None,
        }
    return {"summary": summary, "rows": rows}


def _bench_frame_task(frame, kitti_dir, boxes, settings, camera_range):
    """:func:`_bench_frame` of one frame id; a worker-process task."""
    return _bench_frame(KittiObject(kitti_dir), frame, boxes, settings, camera_range)


def _bench_frame(dataset, frame, boxes, settings, camera_range):
    fused = fuse_kitti_frame(dataset, frame, boxes, settings.fusion)
    labels = fused.labels if fused.labels is not None else dataset.labels(frame)
    calib = fused.calib
    real = [lab for lab in labels if not lab.is_dontcare]
    pairs = list(enumerate(real))
    pts_ref = transform_points(calib.T_cam0rect_velo, fused.points_velo)
    objects = fused.result.objects
    counts: dict = {}
    if isinstance(boxes, str):  # label boxes: object k is label k (DontCare skipped)
        matched = dict(enumerate(objects))
    else:
        from lidarcam.detectors.evaluate import match_to_labels

        match = match_to_labels(
            [_as_detection(o) for o in objects],
            labels,
            iou=0.5,
            min_height_px=25,
            max_occlusion=settings.max_occlusion,
        )
        counts = {"tp": match.tp, "fp": match.fp, "fn": match.fn}
        det_of_label = [
            j for lab, j in zip(labels, match.label_match, strict=True) if not lab.is_dontcare
        ]  # non-DontCare order, like ``pairs``
        matched = {i: objects[j] for i, j in enumerate(det_of_label) if j is not None}
    rows = [
        _object_row(
            frame,
            lab,
            points_in_label_box(pts_ref, lab) if has_3d_truth(lab) else 0,
            matched.get(i),
            settings,
        )
        for i, lab in pairs
    ]
    if camera_range is not None:
        estimates = camera_range(
            dataset,
            frame,
            calib,
            fused.image,
            [matched.get(i) for i, _ in pairs],
            [lab for _, lab in pairs],
        )
        for row, est, (_, lab) in zip(rows, estimates, pairs, strict=True):
            _add_camera(row, est, lab)
    return rows, counts


def _add_camera(row: dict, est, label: KittiLabel) -> None:
    row["camera_distance_m"] = row["camera_center_m"] = None
    row["camera_distance_error_m"] = row["camera_center_error_m"] = None
    if est is None or est.distance_m is None:
        return
    row["camera_distance_m"] = float(est.distance_m)
    if not row["has_3d_truth"]:  # an estimate, nothing to score it against
        return
    row["camera_distance_error_m"] = round(float(est.distance_m) - row["true_distance_m"], 4)
    if est.center_m is not None:
        row["camera_center_m"] = [float(v) for v in est.center_m]
        row["camera_center_error_m"] = round(
            float(np.linalg.norm(np.asarray(est.center_m) - label.center_m)), 4
        )


def _as_detection(obj):
    from lidarcam.detectors import Detection

    return Detection(tuple(obj.box_xyxy), float(obj.score), -1, obj.label)


CSV_COLUMNS = [
    "frame",
    "class",
    "occluded",
    "truncated",
    "box_height_px",
    "gt_points",
    "evaluated",
    "matched",
    "true_distance_m",
    "distance_m",
    "distance_error_m",
    "true_center_m",
    "center_m",
    "center_error_m",
    "n_points",
    "reliable",
    "distance_sigma_m",
    "center_sigma_m",
    "reason",
    "camera_distance_m",
    "camera_distance_error_m",
    "camera_center_error_m",
]


def rows_to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        out = {}
        for k in CSV_COLUMNS:
            v = r.get(k)
            if isinstance(v, list | tuple):
                v = " ".join(f"{x:.3f}" for x in v)
            elif isinstance(v, float):
                v = f"{v:.4f}"
            out[k] = "" if v is None else v
        writer.writerow(out)
    return buf.getvalue()


def error_figure(rows: list[dict], path, title: str = "Distance error vs true distance"):
    """Scatter of signed distance error against true distance per class (+ camera if any)."""
    from lidarcam.figures import pyplot
    from lidarcam.io import save_figure

    plt = pyplot()
    scored = [r for r in rows if r["evaluated"]]
    has_camera = any(r.get("camera_distance_error_m") is not None for r in scored)
    fig, axes = plt.subplots(
        1, 2 if has_camera else 1, figsize=(12 if has_camera else 7, 4.5), squeeze=False
    )
    sources = [("", "LiDAR")] + ([("camera_", "camera")] if has_camera else [])
    markers = {"Car": "o", "Van": "s", "Pedestrian": "^", "Cyclist": "D"}
    for ax, (prefix, name) in zip(axes[0], sources, strict=True):
        for cls in sorted({r["class"] for r in scored}):
            pts = [
                (r["true_distance_m"], r[f"{prefix}distance_error_m"])
                for r in scored
                if r["class"] == cls and r.get(f"{prefix}distance_error_m") is not None
            ]
            if pts:
                x, y = zip(*pts, strict=True)
                ax.scatter(x, y, label=cls, marker=markers.get(cls, "o"), alpha=0.8)
        ax.axhline(0, color="k", lw=0.8)
        for lo, _ in DISTANCE_BINS_M[1:]:
            ax.axvline(lo, color="0.8", lw=0.8, ls="--")
        ax.set_xlabel("true distance to nearest surface (m)")
        ax.set_ylabel(f"{name} estimate - truth (m)")
        ax.set_title(f"{name}: signed distance error")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, path)


def write_bench_outputs(bench: dict, out_dir) -> list[Path]:
    from lidarcam.io import write_json, write_text_atomic

    out_dir = Path(out_dir)
    paths = [
        write_json(out_dir / "summary.json", bench["summary"]),
        write_text_atomic(out_dir / "objects.csv", rows_to_csv(bench["rows"])),
    ]
    scored = [r for r in bench["rows"] if r["evaluated"]]
    if scored:  # figures of nothing (every frame skipped) would only mislead
        paths.append(error_figure(bench["rows"], out_dir / "distance_error.png"))
        paths.append(sigma_figure(scored, out_dir / "distance_sigma.png"))
    return paths


def format_table(summary: dict, source: str = "lidar") -> str:
    """A short aligned text table of the per-class and per-bin stats."""
    stats = summary[source]
    lines = [
        f"{'group':14s} {'n':>4s} {'no est':>7s} {'med |err|':>10s} {'p90 |err|':>10s} "
        f"{'med ctr':>8s}"
    ]

    def fmt(v, pct=False):
        if v is None:
            return "-"
        return f"{v:.0%}" if pct else f"{v:.3f}"

    groups = (
        [("all", stats["all"])]
        + list(stats["by_class"].items())
        + [(f"{k} m", v) for k, v in stats["by_distance"].items()]
    )
    for name, s in groups:
        lines.append(
            f"{name:14s} {s['n']:4d} {fmt(s['share_without_estimate'], True):>7s} "
            f"{fmt(s['median_abs_distance_error_m']):>10s} "
            f"{fmt(s['p90_abs_distance_error_m']):>10s} "
            f"{fmt(s['median_center_error_m']):>8s}"
        )
    return "\n".join(lines)
