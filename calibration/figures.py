"""Figures of a calibration run: per-capture error bars, LiDAR-on-image overlays, board
coverage (:mod:`.coverage`), per-ring range corrections (matplotlib and OpenCV are
imported when drawing)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidarcam.geometry import transform_points
from lidarcam.io import save_figure, write_image

from .coverage import plot_coverage, ring_elevations_deg
from .report import ERROR_KEYS, CaptureRow


def plot_errors(captures: Sequence[CaptureRow], path: str | os.PathLike) -> Path:
    """The three per-capture error bar charts (as MATLAB's), used captures in blue, rejected
    in grey, the mean over used captures as a dashed line."""
    from lidarcam.figures import pyplot

    plt = pyplot()
    ids = [c.id for c in captures]
    fig, axes = plt.subplots(3, 1, figsize=(max(8, 0.28 * len(ids) + 2), 9), sharex=True)
    titles = {
        "translation_error_m": ("Translation error", "cm", 100.0),
        "rotation_error_deg": ("Rotation error", "deg", 1.0),
        "reprojection_error_px": ("Reprojection error", "px", 1.0),
    }
    x = np.arange(len(ids))
    for ax, key in zip(axes, ERROR_KEYS):
        title, unit, mult = titles[key]
        raw = [getattr(c, key) for c in captures]
        vals = np.array([np.nan if v is None else v * mult for v in raw])
        used = np.array([c.used for c in captures])
        colours = np.where(used, "tab:blue", "0.7")
        ax.bar(x, np.nan_to_num(vals), color=colours)
        good = vals[used & np.isfinite(vals)]
        if good.size:
            ax.axhline(
                good.mean(), ls="--", color="tab:red", label=f"mean (used) {good.mean():.2f} {unit}"
            )
            ax.legend(loc="upper right", fontsize=8)
        ax.set_ylabel(unit)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels(ids, rotation=90, fontsize=7)
    fig.suptitle("Per-capture errors (grey: not used)", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)


def overlay_image(
    image_bgr: np.ndarray,
    points_lidar: np.ndarray,
    T_cam_lidar: np.ndarray,
    camera,
    corners_cam: np.ndarray | None,
    corners_lidar: np.ndarray | None,
    board_points_lidar: np.ndarray | None = None,
    label: str = "",
    scale: float = 0.5,
) -> np.ndarray:
    """The image with the LiDAR points projected (coloured by depth), the camera's board
    corners (green) and the LiDAR's board corners (magenta) drawn; resized by ``scale``."""
    import cv2

    from lidarcam.figures import depth_colours, draw_label
    from lidarcam.projection import project_points

    out = image_bgr
    if scale != 1.0:
        out = cv2.resize(image_bgr, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    else:
        out = image_bgr.copy()
    h, w = out.shape[:2]
    proj = project_points(points_lidar, T_cam_lidar, camera)
    order = np.argsort(-proj.depth)  # far first, near on top
    uv = np.round(proj.uv[order] * scale).astype(np.int64)
    colours = depth_colours(proj.depth[order], max_depth_m=8.0)
    for du in (0, 1):  # 2x2 dots, vectorised (tens of thousands of points)
        for dv in (0, 1):
            u, v = uv[:, 0] + du, uv[:, 1] + dv
            ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
            out[v[ok], u[ok]] = colours[ok]
    if board_points_lidar is not None and len(board_points_lidar):
        pb = project_points(board_points_lidar, T_cam_lidar, camera)
        for u, v in pb.uv * scale:
            cv2.circle(out, (int(round(u)), int(round(v))), 3, (255, 255, 255), 1, cv2.LINE_AA)

    def polygon(corners_in_cam, colour, thickness):
        uv_c, ok = camera.project(corners_in_cam)
        if not ok.all():
            return
        pts = np.round(uv_c * scale).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], True, colour, thickness, cv2.LINE_AA)
        for p in pts.reshape(-1, 2):
            cv2.circle(out, tuple(int(c) for c in p), 4 + thickness, colour, 2, cv2.LINE_AA)

    if corners_lidar is not None:
        polygon(transform_points(T_cam_lidar, corners_lidar), (255, 0, 255), 3)
    if corners_cam is not None:
        polygon(corners_cam, (0, 255, 0), 1)
    text = f"{label}  green: camera board, magenta: LiDAR board, white: LiDAR board points"
    draw_label(out, text, (5, 18), scale=0.5)
    return out


def write_overlay(path: str | os.PathLike, image: np.ndarray) -> Path:
    return write_image(path, image)


def plot_ring_corrections(doc: dict, path: str | os.PathLike) -> Path:
    """The LiDAR's per-ring range corrections with their 1-sigma bars
    (:func:`.report.ring_corrections_document` mapping)."""
    from lidarcam.figures import pyplot

    plt = pyplot()
    rings = np.asarray(doc["ring"])
    corr = 1000 * np.asarray(doc["correction_m"])
    std = 1000 * np.asarray(doc["std_m"])
    fig, ax = plt.subplots(figsize=(max(6, 0.4 * rings.size + 2), 3.5))
    ax.bar(rings, corr, yerr=std, color="tab:blue", capsize=3)
    ax.axhline(
        float(corr.mean()), color="tab:red", ls="--", lw=1, label=f"mean {corr.mean():+.1f} mm"
    )
    ax.axhline(0, color="0.3", lw=0.8)
    ax.set_xticks(rings)
    ax.set_xlabel("ring")
    ax.set_ylabel("range correction (mm)")
    ax.set_title("LiDAR per-ring range corrections (added to each ring's ranges)")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def write_figures(
    folder: Path,
    rows: Sequence[CaptureRow],
    outcomes,
    ring_corrections: dict | None,
    camera=None,
    T_cam_lidar: np.ndarray | None = None,
) -> list[Path]:
    """``errors.png``, ``coverage.png`` (when any capture has features; with ``camera`` and
    ``T_cam_lidar``, both fields of view, :func:`.coverage.plot_coverage`) and
    ``ring_corrections.png`` (when estimated) in ``folder``; ``outcomes`` aligned with
    ``rows``. Returns the paths written."""
    paths = [plot_errors(rows, folder / "errors.png")]
    boards = [
        (o.id, o.features.image.corners_cam, row.used)
        for o, row in zip(outcomes, rows)
        if o.features is not None
    ]
    if boards:
        cloud = next((o.cloud for o in outcomes if o.cloud is not None and len(o.cloud)), None)
        elevations = ring_elevations_deg(cloud) if cloud is not None else None
        paths.append(
            plot_coverage(boards, folder / "coverage.png", camera, T_cam_lidar, elevations)
        )
    if ring_corrections:
        paths.append(plot_ring_corrections(ring_corrections, folder / "ring_corrections.png"))
    return paths


def write_overlays(
    folder: Path, outcomes, rows: Sequence[CaptureRow], T_cam_lidar: np.ndarray, camera, scale
) -> list[Path]:
    """One ``<id>.jpg`` overlay (:func:`overlay_image`) per capture with features and a
    cloud, in ``folder``; captures whose image cannot be read again are skipped."""
    from lidarcam.errors import DataError
    from lidarcam.io import read_image

    paths = []
    for o, row in zip(outcomes, rows):
        if o.features is None or o.cloud is None:
            continue
        try:
            image = read_image(o.image_path)
        except DataError:
            continue
        err = row.reprojection_error_px
        label = f"{o.id} {'used' if row.used else 'NOT USED'}" + (
            f" reproj {err:.1f} px" if err is not None else ""
        )
        img = overlay_image(
            image,
            o.cloud.xyz,
            T_cam_lidar,
            camera,
            o.features.image.corners_cam,
            o.features.lidar.corners_lidar,
            o.features.lidar.points,
            label,
            scale,
        )
        paths.append(write_overlay(folder / f"{o.id}.jpg", img))
    return paths
