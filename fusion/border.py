"""Objects cut by the image border: the LiDAR sees on past the image's edge.

A box touching the left or right border of the image holds only the visible part of its
object; the rest (often the nearest part, for a car passing close by) lies beyond the edge,
where the LiDAR still sees it. For such boxes the object's cluster is followed past the
border: the points in front of the camera that project beyond that edge, within the box's
rows and the object's reach, in the same cluster as its points next to the border.
"""

from __future__ import annotations

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.fusion.arrays import row_norms, take_rows

BORDER_PX = 2.0  # a box side this close to the image edge is taken as cut by it


def border_sides(box, camera: CameraModel) -> tuple[bool, bool]:
    """(left, right): whether a (x1, y1, x2, y2) box touches the left / right image border."""
    return bool(box[0] <= BORDER_PX), bool(box[2] >= camera.width - BORDER_PX)


def extend_past_border(
    object_ref: np.ndarray,
    beyond_ref: np.ndarray,
    beyond_uv: np.ndarray,
    box,
    camera: CameraModel,
    max_extent_m: float,
    cluster,
    object_uv: np.ndarray | None = None,
) -> np.ndarray:
    """The points past the image border that belong to an object whose box the border cuts.

    Args:
        object_ref: (K, 3) the object's chosen points in the box, sensor-centred frame, metres.
        beyond_ref: (M, 3) the (non-ground) points past the border, same frame.
        beyond_uv: (M, 2) their pixels (u < 0 or u >= width).
        box: (x1, y1, x2, y2) pixels; only the sides it touches are searched past.
        max_extent_m: how far the object may reach (the class's size).
        cluster: ``cluster(points (N, 3)) -> (N,) labels`` (the fusion's clustering).
        object_uv: (K, 2) pixels of the object's points: only those in the quarter of the box
            next to the border are clustered with the points past it (None: all).
    Returns:
        (J,) int64 positions into ``beyond_ref``: the points past the border, in the rows of the
        box, within the object's range span widened by ``max_extent_m`` both ways, in the
        cluster of most of the object's points.
    """
    left, right = border_sides(box, camera)
    if object_ref.shape[0] == 0 or beyond_ref.shape[0] == 0 or not (left or right):
        return np.zeros(0, np.int64)
    u, v = beyond_uv[:, 0], beyond_uv[:, 1]
    r_obj = row_norms(object_ref)
    r = row_norms(beyond_ref)
    side = (u < 0) if left and not right else (u >= camera.width) if right and not left else True
    # Within reach of the object: its points' bounding box grown by the class's size.
    within = side & (v >= box[1]) & (v <= box[3])
    within &= (r >= r_obj.min() - max_extent_m) & (r <= r_obj.max() + max_extent_m)
    for i in range(3):  # column by column: the same test as on the (M, 3) array, faster
        c = object_ref[:, i]
        b = beyond_ref[:, i]
        within &= (b >= c.min() - max_extent_m) & (b <= c.max() + max_extent_m)
    near = np.flatnonzero(within)
    if near.size == 0:
        return near.astype(np.int64)
    # The object's points next to the border carry the connection past it.
    band = object_ref
    if object_uv is not None:
        w = box[2] - box[0]
        u_obj = object_uv[:, 0]
        edge = (u_obj <= box[0] + 0.25 * w) if left else np.zeros(len(u_obj), bool)
        if right:
            edge |= u_obj >= box[2] - 0.25 * w
        if np.count_nonzero(edge) >= 3:
            band = take_rows(object_ref, edge)
    labels = cluster(np.vstack([band, take_rows(beyond_ref, near)]))
    own = np.bincount(labels[: band.shape[0]]).argmax()
    return near[labels[band.shape[0] :] == own].astype(np.int64)
