"""``coverage.png``: where the boards were, against what both sensors can see.

Three panels: the camera image (the boards' outlines where the camera saw them, the LiDAR's
rings projected at the boards' median distance, and the image cells no board covered,
shaded: where one more board would help), a top view (the camera's horizontal field of view,
the LiDAR's position, the boards) and a side view (the camera's vertical field of view, the
LiDAR's vertical one from its lowest to its highest ring, the boards). Boards are numbered
by their capture id; the numbers are spread apart (a few hundred steps of pairwise
repulsion) and tied to their board by a leader line, so 40 boards stay readable.
matplotlib is imported when drawing.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidarcam.geometry import invert_transform, transform_points
from lidarcam.io import save_figure

from .plan_features import ring_elevations_rad

GRID_CELLS = (4, 3)  # image cells (columns, rows) checked for a board
MAX_RINGS_DRAWN = 64


def ring_elevations_deg(cloud) -> np.ndarray:
    """(R,) sorted elevation angles (degrees) of a multi-beam LiDAR's rings, from one cloud
    in the LiDAR frame (:func:`.plan_features.ring_elevations_rad` of its returns beyond
    0.5 m); empty without points."""
    xyz = np.asarray(cloud.xyz, dtype=np.float64).reshape(-1, 3)
    keep = np.isfinite(xyz).all(axis=1) & (np.hypot(xyz[:, 0], xyz[:, 1]) > 0.5)
    ring = np.asarray(cloud.fields["ring"])[keep] if "ring" in cloud.fields else None
    return np.degrees(ring_elevations_rad(xyz[keep], ring))


def spread_labels(
    anchors: np.ndarray, min_dist: float = 0.045, iterations: int = 300
) -> np.ndarray:
    """(N, 2) label positions near ``anchors`` (N, 2) (axes fractions, 0..1) with no two
    closer than about ``min_dist``: pairwise repulsion, a weak pull to the anchor, kept in
    the axes."""
    anchors = np.asarray(anchors, dtype=np.float64).reshape(-1, 2)
    n = len(anchors)
    rng = np.random.default_rng(0)
    pos = anchors + rng.normal(0.0, min_dist / 4, anchors.shape)
    for k in range(iterations):
        d = pos[:, None, :] - pos[None, :, :]
        dist = np.linalg.norm(d, axis=2) + np.eye(n)
        push = np.clip(min_dist - dist, 0.0, None) * (1 - np.eye(n))
        pos += 0.5 * (d / dist[..., None] * push[..., None]).sum(axis=1)
        pos += 0.02 * (1 - k / iterations) * (anchors - pos)  # the pull fades out
        pos = np.clip(pos, 0.02, 0.98)
    return pos


def _label(ax, texts, anchors_data, colours) -> None:
    """Numbers spread apart (:func:`spread_labels`, in the axes' current frame) with leader
    lines to their anchors; placed in data coordinates, so they stay by their boards."""
    if not len(texts):
        return
    ax.apply_aspect()
    ax.set_xlim(ax.get_xlim())
    ax.set_ylim(ax.get_ylim())
    anchors_data = np.asarray(anchors_data, dtype=np.float64)
    to_axes = ax.transData + ax.transAxes.inverted()
    placed = to_axes.inverted().transform(spread_labels(to_axes.transform(anchors_data)))
    from matplotlib.collections import LineCollection

    leaders = np.stack([anchors_data, placed], axis=1)
    ax.add_collection(LineCollection(leaders, colors=colours, linewidths=0.5, alpha=0.7))
    box = {"boxstyle": "round,pad=0.12", "fc": "white", "ec": "none", "alpha": 0.8}
    for text, p, colour in zip(texts, placed, colours):
        ax.text(*p, text, fontsize=7, color=colour, ha="center", va="center", bbox=box)


def _ray_directions(camera, uv: np.ndarray) -> np.ndarray:
    rays = np.column_stack([camera.normalised_from_pixels(uv), np.ones(len(uv))])
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def _lidar_ring_points(
    elevation_deg: float, distance_m: float, T_cam_lidar: np.ndarray
) -> np.ndarray:
    """(360, 3) points of one ring at ``distance_m`` from the LiDAR, in the camera frame."""
    az = np.radians(np.arange(-180.0, 180.0, 1.0))
    e = np.radians(elevation_deg)
    ring = distance_m * np.column_stack(
        [np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.full(az.size, np.sin(e))]
    )
    return transform_points(T_cam_lidar, ring)


def _uncovered_cells(polygons_px, camera, in_lidar_view) -> list[tuple[float, float, float, float]]:
    """(x0, y0, w, h) of the image cells no board polygon reaches (cell centre inside a
    polygon or a polygon's centre inside the cell) that the LiDAR sees."""
    from matplotlib.path import Path as MplPath

    cols, rows = GRID_CELLS
    w, h = camera.width / cols, camera.height / rows
    paths = [MplPath(p) for p in polygons_px]
    centres = [p.mean(axis=0) for p in polygons_px]
    out = []
    for i in range(cols):
        for j in range(rows):
            x0, y0 = i * w, j * h
            mid = (x0 + w / 2, y0 + h / 2)
            hit = any(p.contains_point(mid) for p in paths) or any(
                x0 <= c[0] < x0 + w and y0 <= c[1] < y0 + h for c in centres
            )
            if not hit and in_lidar_view(np.array([mid])):
                out.append((x0, y0, w, h))
    return out


def plot_coverage(
    boards: Sequence[tuple[str, np.ndarray, bool]],
    path: str | os.PathLike,
    camera=None,
    T_cam_lidar: np.ndarray | None = None,
    elevations_deg: np.ndarray | None = None,
) -> Path:
    """Where the boards were against both fields of view (module docstring).

    Args:
        boards: (id, corners_cam (4, 3) backing-board corners in the camera frame (m), used)
            per capture with an image board.
        path: the PNG to write.
        camera: the camera model (None: no image panel and no camera field of view).
        T_cam_lidar: (4, 4) the extrinsic (None: no LiDAR field of view).
        elevations_deg: (R,) the LiDAR's ring elevations (:func:`ring_elevations_deg`).
    Returns:
        The path written.
    """
    from lidarcam.figures import pyplot

    plt = pyplot()
    have_image = camera is not None
    fig, axes = plt.subplots(
        1, 3 if have_image else 2, figsize=(19 if have_image else 12, 6),
        gridspec_kw={"width_ratios": [1.6, 1, 1] if have_image else [1, 1]},
    )  # fmt: skip
    ax_img, ax_top, ax_side = axes if have_image else (None, *axes)
    ids = [b[0].replace("pose", "") for b in boards]
    corners = [np.asarray(b[1], dtype=np.float64).reshape(4, 3) for b in boards]
    colours = ["tab:blue" if b[2] else "0.55" for b in boards]
    centres = np.array([c.mean(axis=0) for c in corners]).reshape(-1, 3)
    far_m = 1.2 * float(np.linalg.norm(centres, axis=1).max(initial=3.0))
    distance_m = float(np.median(np.linalg.norm(centres, axis=1))) if len(centres) else 3.0
    elevations = np.sort(np.asarray(elevations_deg if elevations_deg is not None else []))
    lidar = T_cam_lidar is not None and elevations.size >= 2
    origin_lidar = T_cam_lidar[:3, 3] if T_cam_lidar is not None else None

    # top view (x right, z forward) and side view (z forward, up = -y)
    for ax, a, sign in ((ax_top, 0, 1.0), (ax_side, 2, -1.0)):
        for c, colour in zip(corners, colours):
            loop = np.vstack([c, c[:1]])
            xs, ys = (loop[:, 2], sign * loop[:, 1]) if a == 2 else (loop[:, 0], loop[:, 2])
            ax.plot(xs, ys, color=colour, lw=1.3)
        ax.scatter([0], [0], color="k", marker="^", zorder=5, label="camera")
        if origin_lidar is not None:
            p = origin_lidar
            xy = (p[2], -p[1]) if a == 2 else (p[0], p[2])
            ax.scatter(*xy, color="tab:red", marker="s", zorder=5, label="LiDAR")
        ax.grid(alpha=0.3)
        ax.set_aspect("equal", adjustable="datalim")
    ax_top.set_xlabel("x right (m)")
    ax_top.set_ylabel("z forward (m)")
    ax_side.set_xlabel("z forward (m)")
    ax_side.set_ylabel("up (m)")
    if have_image:
        cx, cy = camera.K[0, 2], camera.K[1, 2]
        w, h = camera.width - 1.0, camera.height - 1.0
        horiz = _ray_directions(camera, np.array([[0.0, cy], [w, cy]]))
        vert = _ray_directions(camera, np.array([[cx, 0.0], [cx, h]]))
        horiz, vert = (r / np.maximum(r[:, 2:], 0.05) * far_m for r in (horiz, vert))
        ax_top.fill(
            [0, horiz[0, 0], horiz[1, 0]], [0, horiz[0, 2], horiz[1, 2]],
            color="tab:green", alpha=0.12, label="camera field of view",
        )  # fmt: skip
        ax_side.fill(
            [0, vert[0, 2], vert[1, 2]], [0, -vert[0, 1], -vert[1, 1]],
            color="tab:green", alpha=0.12, label="camera field of view",
        )  # fmt: skip
    if lidar:
        forward = invert_transform(T_cam_lidar)[:3, :3] @ np.array([0.0, 0.0, 1.0])
        azimuth = np.arctan2(forward[1], forward[0])
        label = f"LiDAR rings {elevations[0]:+.1f}..{elevations[-1]:+.1f} deg"
        for e in np.radians([elevations[0], elevations[-1]]):
            d = far_m * np.array(
                [np.cos(e) * np.cos(azimuth), np.cos(e) * np.sin(azimuth), np.sin(e)]
            )
            end = transform_points(T_cam_lidar, d[None])[0]
            xs, ys = [origin_lidar[2], end[2]], [-origin_lidar[1], -end[1]]
            ax_side.plot(xs, ys, color="tab:red", lw=1, ls="--", label=label)
            label = None
    for ax in (ax_top, ax_side):
        ax.autoscale()
        ax.legend(loc="lower right", fontsize=7)
    ax_top.set_title("top view (camera frame; grey: not used)", fontsize=10)
    ax_side.set_title("side view", fontsize=10)
    image_labels = None
    if have_image:
        image_labels = _draw_image_panel(
            ax_img, camera, corners, colours, ids, T_cam_lidar, elevations, distance_m
        )
    fig.tight_layout()  # the final axes sizes, then the labels in them
    _label(ax_top, ids, centres[:, [0, 2]], colours)
    _label(ax_side, ids, np.column_stack([centres[:, 2], -centres[:, 1]]), colours)
    if image_labels is not None:
        _label(ax_img, *image_labels)
    return save_figure(fig, path)


def _draw_image_panel(ax, camera, corners, colours, ids, T_cam_lidar, elevations, distance_m):
    """The camera image: board outlines, the LiDAR's rings at ``distance_m``, the cells no
    board covered (inside the LiDAR's view) shaded."""
    from matplotlib.patches import Rectangle

    W, H = camera.width, camera.height
    ax.add_patch(Rectangle((0, 0), W, H, fill=False, color="k", lw=1))
    polygons, anchors, label_ids, label_colours = [], [], [], []
    for c, colour, cid in zip(corners, colours, ids):
        uv, ok = camera.project(c)
        if not ok.all():
            continue
        polygons.append(uv)
        loop = np.vstack([uv, uv[:1]])
        ax.plot(loop[:, 0], loop[:, 1], color=colour, lw=1.2)
        anchors.append(uv.mean(axis=0))
        label_ids.append(cid)
        label_colours.append(colour)
    lidar = T_cam_lidar is not None and elevations.size >= 2
    if lidar:
        step = max(1, int(np.ceil(elevations.size / MAX_RINGS_DRAWN)))
        for k, e in enumerate(elevations[::step]):
            pts = _lidar_ring_points(float(e), distance_m, T_cam_lidar)
            pts = pts[pts[:, 2] > 0.1]
            uv, ok = camera.project(pts)
            uv = uv[ok]
            inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            ax.plot(uv[inside, 0], uv[inside, 1], ".", ms=0.8, color="tab:red", alpha=0.6,
                    label=f"LiDAR rings at {distance_m:.1f} m" if k == 0 else None)  # fmt: skip
    T_lidar_cam = invert_transform(T_cam_lidar) if lidar else None

    def in_lidar_view(uv):
        if not lidar:
            return np.ones(len(uv), bool)
        p_cam = _ray_directions(camera, uv) * distance_m
        p = transform_points(T_lidar_cam, p_cam)
        e = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
        return (e >= elevations[0]) & (e <= elevations[-1])

    gaps = _uncovered_cells(polygons, camera, in_lidar_view)
    cols, rows = GRID_CELLS
    cw, ch = W / cols, H / rows
    blind = [
        (i * cw, j * ch)
        for i in range(cols)
        for j in range(rows)
        if lidar and not in_lidar_view(np.array([[(i + 0.5) * cw, (j + 0.5) * ch]]))[0]
    ]
    for k, (x0, y0) in enumerate(blind):
        label = f"outside the LiDAR's rings at {distance_m:.1f} m" if k == 0 else None
        ax.add_patch(
            Rectangle((x0, y0), cw, ch, color="0.5", alpha=0.15, lw=0, hatch="//", label=label)
        )
    for k, (x0, y0, w, h) in enumerate(gaps):
        label = "no board here (a board would help)" if k == 0 else None
        ax.add_patch(Rectangle((x0, y0), w, h, color="tab:orange", alpha=0.18, lw=0, label=label))
    ax.set_xlim(-0.02 * W, 1.02 * W)
    ax.set_ylim(1.02 * H, -0.02 * H)
    ax.set_aspect("equal")
    ax.set_title(
        f"camera image {W}x{H}: boards where the camera saw them; "
        f"{len(gaps)} of {GRID_CELLS[0] * GRID_CELLS[1]} cells without a board",
        fontsize=10,
    )
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.legend(loc="lower right", fontsize=7)
    return label_ids, anchors, label_colours
