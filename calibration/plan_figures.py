"""``next_poses.json`` and ``next_poses.png`` of a plan (:mod:`.plan`): the proposed boards'
outlines, numbered, on the camera image; a top view (LiDAR x-y: the camera's field of view,
the range limits, the existing and the proposed boards) and a side view (the LiDAR's rings
as a scan fan, the boards' heights)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.geometry import invert_transform, transform_points

from .features import CaptureFeatures
from .plan import Plan
from .plan_features import board_outline, canonical_from_plan

log = logging.getLogger(__name__)

_COLOURS = ("tab:red", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def write_plan(
    out_dir: str | Path,
    plan: Plan,
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    image_bgr: np.ndarray | None = None,
    figure: bool = True,
) -> list[Path]:
    """Write ``next_poses.json`` (:meth:`Plan.to_dict`) and, with ``figure``,
    ``next_poses.png`` into ``out_dir`` (atomically); returns the paths written."""
    from lidarcam.io import write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_json(out / "next_poses.json", plan.to_dict())]
    if figure:
        paths.append(
            plan_figure(
                out / "next_poses.png", plan, captures, T_cam_lidar, camera, board, image_bgr
            )
        )
    return paths


def _segments(T_lidar_board: np.ndarray, board: Board) -> np.ndarray:
    """(5, 3) closed outline of the backing board, LiDAR frame."""
    c = transform_points(T_lidar_board, board.outer_corner_points())
    return np.vstack([c, c[:1]])


def plan_figure(
    path: str | Path,
    plan: Plan,
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    image_bgr: np.ndarray | None = None,
) -> Path:
    """``next_poses.png``: the image with the proposed outlines, a top and a side view."""
    from lidarcam.figures import pyplot
    from lidarcam.io import save_figure

    plt = pyplot()
    fig = plt.figure(figsize=(15, 6.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.5, 1.0))
    ax_img = fig.add_subplot(grid[:, 0])
    ax_top = fig.add_subplot(grid[0, 1])
    ax_side = fig.add_subplot(grid[1, 1])
    T_lidar_cam = invert_transform(T_cam_lidar)

    # the image, with the existing boards (grey) and the proposed ones (numbered)
    if image_bgr is not None:
        img = image_bgr[:, :, ::-1] if image_bgr.ndim == 3 else image_bgr
        ax_img.imshow(img, cmap="gray" if img.ndim == 2 else None)
    ax_img.set_xlim(0, camera.width)
    ax_img.set_ylim(camera.height, 0)
    ax_img.set_aspect("equal")
    for cap in captures:
        uv, ok = camera.project(transform_points(cap.image.T_cam_board, board_outline(board)))
        if ok.all():
            ax_img.plot(*np.vstack([uv, uv[:1]]).T, color="0.7", lw=1, ls="--")
    placed: list[np.ndarray] = []
    for k, pose in enumerate(plan.poses):
        colour = _COLOURS[k % len(_COLOURS)]
        T_canon = canonical_from_plan(pose.T_cam_board, board)
        uv, _ = camera.project(transform_points(T_canon, board_outline(board)))
        ax_img.fill(*uv.T, color=colour, alpha=0.15)
        ax_img.plot(*np.vstack([uv, uv[:1]]).T, color=colour, lw=2)
        top = camera.project(transform_points(T_canon, board.outer_corner_points()[:2]))[0]
        ax_img.plot(*top.T, color=colour, lw=4)  # the top edge (board -y: corners 0, 1)
        centre = camera.project(pose.T_cam_board[:3, 3][None])[0][0]
        while any(np.hypot(*(centre - p)) < 0.05 * camera.width for p in placed):
            centre = centre + [0.0, 0.06 * camera.width]  # labels must not hide each other
        placed.append(centre)
        ax_img.text(
            *centre,
            str(k + 1),
            color="white",
            fontsize=16,
            ha="center",
            va="center",
            bbox={"facecolor": colour, "alpha": 0.8, "boxstyle": "circle"},
        )
    ax_img.set_title("proposed boards (numbered; thick line: the board's top edge)")
    lines = [f"{k + 1}: {p.hint}" for k, p in enumerate(plan.poses)]
    fig.text(0.01, 0.01, "\n".join(lines), fontsize=9, va="bottom", ha="left")

    # top view (LiDAR x forward, y left) and side view (range along x-y, height z)
    lo, hi = plan.range_m or (None, None)
    far = 7.0
    for cap in captures:
        seg = _segments(T_lidar_cam @ cap.image.T_cam_board, board)
        ax_top.plot(seg[:, 1], seg[:, 0], color="0.5", lw=2)
        ax_side.plot(np.hypot(seg[:, 0], seg[:, 1]), seg[:, 2], color="0.5", lw=2)
        far = max(far, float(np.hypot(seg[:, 0], seg[:, 1]).max()) + 1)
    for k, pose in enumerate(plan.poses):
        colour = _COLOURS[k % len(_COLOURS)]
        seg = _segments(T_lidar_cam @ canonical_from_plan(pose.T_cam_board, board), board)
        ax_top.plot(seg[:, 1], seg[:, 0], color=colour, lw=3)
        c = seg[:4].mean(axis=0)
        ax_top.text(c[1], c[0], f" {k + 1}", color=colour, fontsize=12, weight="bold")
        r = np.hypot(seg[:, 0], seg[:, 1])
        ax_side.plot(r, seg[:, 2], color=colour, lw=3)
        ax_side.text(r[:4].mean(), seg[:4, 2].mean(), f" {k + 1}", color=colour, fontsize=12)
        far = max(far, float(r.max()) + 1)
    # camera field of view in the top view: rays of the image's left and right borders
    cam_l = T_lidar_cam[:3, 3]
    for u in (0.0, camera.width - 1.0):
        ray = camera.unproject(np.array([[u, camera.height / 2]]))[0]
        if np.isfinite(ray).all():
            end = transform_points(T_lidar_cam, (ray / np.linalg.norm(ray) * far)[None])[0]
            ax_top.plot([cam_l[1], end[1]], [cam_l[0], end[0]], color="tab:blue", lw=1)
    a = np.linspace(-np.pi / 2, np.pi / 2, 100)
    for r in (lo, hi):
        if r:
            ax_top.plot(
                cam_l[1] + r * np.sin(a), cam_l[0] + r * np.cos(a), color="tab:blue", ls=":", lw=1
            )
    if plan.scan is not None:
        for e in plan.scan.elevations_rad:  # the scan fan
            ax_side.plot([0, far * np.cos(e)], [0, far * np.sin(e)], color="tab:cyan", lw=0.6)
        if plan.scan.ground_lidar is not None:
            # the ground's height along the camera's viewing direction (it may be tilted)
            n, d = plan.scan.ground_lidar
            azimuth = np.arctan2(T_lidar_cam[1, 2], T_lidar_cam[0, 2])
            along = n[0] * np.cos(azimuth) + n[1] * np.sin(azimuth)
            r = np.array([0.0, far])
            ax_side.plot(r, (d - r * along) / n[2], color="tab:brown", lw=1.5)
            ax_side.text(0.1, d / n[2] + 0.05, "ground", color="tab:brown", fontsize=8)
    ax_top.plot(0, 0, "k^")
    ax_top.set_xlim(far, -far)  # y left is on the left of the plot
    ax_top.set_ylim(-0.5, far)
    ax_top.set_aspect("equal")
    ax_top.set_xlabel("LiDAR y (m, left)")
    ax_top.set_ylabel("LiDAR x (m)")
    ax_top.set_title("top view: camera field of view (blue), existing boards (grey), proposed")
    ax_side.set_xlim(0, far)
    ax_side.set_xlabel("horizontal range from the LiDAR (m)")
    ax_side.set_ylabel("height (m)")
    ax_side.set_title("side view: the LiDAR's rings, the boards")
    std = plan.predicted_std_now
    fig.suptitle(
        "predicted 1-sigma now: translation "
        + ", ".join(f"{v * 100:.2f}" for v in std["translation_m"])
        + " cm; rotation "
        + ", ".join(f"{v:.3f}" for v in std["rotation_deg"])
        + " deg"
        + f" (target {plan.target['translation_m'] * 100:g} cm, "
        + f"{plan.target['rotation_deg']:g} deg: "
        + ("met)" if plan.enough else "not met)")
    )
    fig.tight_layout(rect=(0, 0.03 + 0.025 * len(lines), 1, 1))
    out = save_figure(fig, path)
    plt.close(fig)
    return out
