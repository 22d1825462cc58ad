"""Fusion figures: the image with the LiDAR points, the boxes and their distances."""

from __future__ import annotations

import numpy as np

from lidarcam.figures import depth_colours, draw_label
from lidarcam.fusion.associate import FusionResult


def fusion_overlay(
    image_bgr: np.ndarray, result: FusionResult, max_depth_m: float = 60.0
) -> np.ndarray:
    """The image darkened, every projected point as a small dot coloured by depth, the points
    each object used drawn large, and each box with its label, distance and 1-sigma."""
    import cv2

    out = (image_bgr * 0.6).astype(np.uint8)
    proj = result.projection
    colours = depth_colours(proj.depth, max_depth_m)
    for (u, v), c in zip(proj.uv.astype(int), colours, strict=True):
        out[max(v, 0), max(u, 0)] = c
    position = {int(i): k for k, i in enumerate(proj.index)}
    for obj in result.objects:
        x1, y1, x2, y2 = (int(round(v)) for v in obj.box_xyxy)
        colour = (80, 220, 80) if obj.reliable else (0, 170, 255)
        if obj.distance_m is None:
            colour = (60, 60, 230)
        for i in obj.point_index:
            k = position.get(int(i))
            if k is not None:
                u, v = proj.uv[k]
                cv2.circle(out, (int(u), int(v)), 2, tuple(int(x) for x in colours[k]), -1)
        cv2.rectangle(out, (x1, y1), (x2, y2), colour, 2)
        text = obj.label or "object"
        if obj.distance_m is None:
            text += " no points"
        elif obj.distance_sigma_m is not None:
            text += f" {obj.distance_m:.1f}+-{obj.distance_sigma_m:.1f} m"
        else:
            text += f" {obj.distance_m:.1f} m"
        draw_label(out, text, (x1, y1 - 3), colour, 0.45)
    draw_label(
        out,
        "green: reliable  orange: flagged  red: no estimate   dots: depth "
        f"(red near, blue {max_depth_m:.0f} m)",
        (5, out.shape[0] - 6),
        (255, 255, 255),
        0.45,
    )
    return out
