"""Drawing helpers shared by the figure makers (OpenCV drawing; matplotlib set to Agg)."""

from __future__ import annotations

import numpy as np


def pyplot():
    """matplotlib.pyplot with the non-interactive Agg backend (safe without a screen)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def depth_colours(depth_m: np.ndarray, max_depth_m: float | None = None) -> np.ndarray:
    """(N, 3) uint8 BGR colours for depths: near = red, far = blue (OpenCV JET, reversed)."""
    import cv2

    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.size == 0:
        return np.zeros((0, 3), np.uint8)
    top = max_depth_m or max(float(np.percentile(depth, 98)), 1e-3)
    scaled = np.clip(255 - depth / top * 255, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(scaled.reshape(-1, 1), cv2.COLORMAP_JET).reshape(-1, 3)


def draw_points(
    image_bgr: np.ndarray,
    uv: np.ndarray,
    depth_m: np.ndarray,
    radius: int = 2,
    max_depth_m: float | None = None,
) -> np.ndarray:
    """A copy of the image with the points drawn as dots coloured by depth."""
    import cv2

    out = image_bgr.copy()
    colours = depth_colours(depth_m, max_depth_m)
    order = np.argsort(-np.asarray(depth_m))  # far first, near drawn on top
    for i in order:
        cv2.circle(
            out,
            (int(round(uv[i, 0])), int(round(uv[i, 1]))),
            radius,
            tuple(int(c) for c in colours[i]),
            -1,
            lineType=cv2.LINE_AA,
        )
    return out


def draw_label(
    image: np.ndarray,
    text: str,
    org: tuple[int, int],
    colour: tuple[int, int, int] = (255, 255, 255),
    scale: float = 0.5,
) -> None:
    """Text with a dark box behind it, in place."""
    import cv2

    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = int(org[0]), int(max(org[1], h + 2))
    cv2.rectangle(image, (x, y - h - 2), (x + w + 2, y + base), (0, 0, 0), -1)
    cv2.putText(image, text, (x + 1, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)
