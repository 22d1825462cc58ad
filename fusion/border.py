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
from lidarcam.jit import njit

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
    # The object's points next to the border carry the connection past it: the quarter of
    # the box next to each cut side (thresholds in pixels; +-inf: no such side).
    edge_lo, edge_hi = -np.inf, np.inf
    if object_uv is not None:
        w = box[2] - box[0]
        if left:
            edge_lo = box[0] + 0.25 * w
        if right:
            edge_hi = box[2] - 0.25 * w
    side = 0 if left and not right else 1 if right and not left else 2
    near, stacked, n_band = _near_border(
        np.asarray(object_ref, np.float64),
        np.asarray(beyond_ref, np.float64),
        np.asarray(beyond_uv, np.float64),
        np.asarray(object_uv if object_uv is not None else np.zeros((0, 2)), np.float64),
        side,
        float(camera.width),
        float(box[1]),
        float(box[3]),
        float(max_extent_m),
        float(edge_lo),
        float(edge_hi),
    )
    if near.size == 0:
        return near
    return _own_cluster(cluster(stacked), n_band, near)


@njit
def _near_border(obj, beyond, uv, obj_uv, side, width, v_lo, v_hi, extent, edge_lo, edge_hi):
    """The candidates past the border and the points to cluster, in one pass over each cloud.

    ``side``: 0 left (u < 0), 1 right (u >= width), 2 both. Returns (near (J,) int64: the
    positions into ``beyond`` in the box's rows ``v_lo <= v <= v_hi`` whose range and x, y,
    z lie within the object's (its points') bounds grown by ``extent``; the (B + J, 3)
    points to cluster: the object's band rows, then ``beyond[near]``; B). The band: the
    object's points with ``u <= edge_lo`` or ``u >= edge_hi`` when at least 3 (else all;
    all when ``obj_uv`` is empty)."""
    k, m = obj.shape[0], beyond.shape[0]
    lo = np.full(4, np.inf)  # bounds of x, y, z, range
    hi = np.full(4, -np.inf)
    for i in range(k):
        for j in range(3):
            lo[j] = min(lo[j], obj[i, j])
            hi[j] = max(hi[j], obj[i, j])
        r = np.sqrt(obj[i, 0] * obj[i, 0] + obj[i, 1] * obj[i, 1] + obj[i, 2] * obj[i, 2])
        lo[3], hi[3] = min(lo[3], r), max(hi[3], r)
    lo -= extent
    hi += extent
    near = np.empty(m, np.int64)
    n = 0
    for i in range(m):
        u, v = uv[i, 0], uv[i, 1]
        if side == 0 and not u < 0 or side == 1 and not u >= width:
            continue
        if not (v >= v_lo and v <= v_hi):
            continue
        x, y, z = beyond[i, 0], beyond[i, 1], beyond[i, 2]
        r = np.sqrt(x * x + y * y + z * z)
        if (
            r >= lo[3]
            and r <= hi[3]
            and x >= lo[0]
            and x <= hi[0]
            and y >= lo[1]
            and y <= hi[1]
            and z >= lo[2]
            and z <= hi[2]
        ):
            near[n] = i
            n += 1
    band = np.empty(k, np.int64)
    b = 0
    for i in range(obj_uv.shape[0]):
        if obj_uv[i, 0] <= edge_lo or obj_uv[i, 0] >= edge_hi:
            band[b] = i
            b += 1
    if b < 3:
        b = k
        for i in range(k):
            band[i] = i
    stacked = np.empty((b + n, 3), np.float64)
    for i in range(b):
        for j in range(3):
            stacked[i, j] = obj[band[i], j]
    for i in range(n):
        for j in range(3):
            stacked[b + i, j] = beyond[near[i], j]
    return near[:n].copy(), stacked, b


@njit
def _own_cluster(labels, n_band, near):
    """``near[labels[n_band:] == own]``, ``own`` the label of most of the first ``n_band``
    points (the smallest such label on a tie, as ``np.bincount(...).argmax()``)."""
    if labels.size != n_band + near.size or (labels.size and labels.min() < 0):
        raise ValueError("cluster() must return one non-negative label per point")
    count = np.zeros(labels[:n_band].max() + 1, np.int64)
    for i in range(n_band):
        count[labels[i]] += 1
    own = np.argmax(count)
    out = np.empty(near.size, np.int64)
    j = 0
    for i in range(near.size):
        if labels[n_band + i] == own:
            out[j] = near[i]
            j += 1
    return out[:j].copy()
