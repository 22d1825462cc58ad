"""Figures of the camera-vs-LiDAR benchmark: label boxes with their mono estimates, and the
stereo disparity with the boxes and the dense stereo-vs-LiDAR depth scatter."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lidarcam.fusion.camera_range import stereo_depth_m


def _fmt(estimate) -> str:
    return "-" if estimate.distance_m is None else f"{estimate.distance_m:.1f}"


def draw_mono_frame(image: np.ndarray, labels, results: dict) -> np.ndarray:
    """A copy of the (H, W, 3) uint8 BGR image with each label box (green: the "auto"
    estimate is reliable, orange: not) and the truth and the ground / height / auto
    distances (metres) above it.

    Args:
        labels: the KITTI labels whose boxes were estimated.
        results: method -> estimates (one per label), for "ground", "height" and "auto".
    """
    import cv2

    from lidarcam.figures import draw_label

    canvas = image.copy()
    for i, lab in enumerate(labels):
        x1, y1, x2, y2 = (int(round(v)) for v in lab.box_xyxy)
        auto = results["auto"][i]
        colour = (0, 220, 0) if auto.reliable else (0, 140, 255)
        cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, 2)
        text = (
            f"gt {lab.nearest_surface_distance_m():.1f} g {_fmt(results['ground'][i])} "
            f"h {_fmt(results['height'][i])} a {_fmt(auto)}"
        )
        draw_label(canvas, text, (max(x1, 0), y1 - 4), colour, scale=0.4)
    return canvas


def save_stereo_figures(out_dir: Path, left, disparity, calib, proj, per_box) -> list[Path]:
    """Write ``stereo_disparity_boxes.png`` (image_2 and its disparity, whole and zoomed on
    the boxes, stereo and LiDAR median depths written in) and ``stereo_vs_lidar_dense.png``
    (stereo depth against LiDAR depth at every LiDAR point in image_2) into ``out_dir``."""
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
    paths = [save_figure(fig, out_dir / "stereo_disparity_boxes.png")]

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
    paths.append(save_figure(fig, out_dir / "stereo_vs_lidar_dense.png"))
    return paths
