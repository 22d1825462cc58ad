"""Euclidean clustering on a voxel grid: connected components of occupied voxels.

Linear in the number of points (a sort and 13 searches), so a full frame clusters in a few
milliseconds; two points join when their voxels touch (26-neighbourhood), i.e. points closer
than one voxel always join and points farther than two voxel diagonals never do.
"""

from __future__ import annotations

import numpy as np

_HALF_NEIGHBOURS = np.array(
    [
        (dx, dy, dz)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if (dx, dy, dz) > (0, 0, 0)
    ],
    dtype=np.int64,
)


def voxel_clusters(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Label (N, 3) points by connected voxel clusters.

    Returns:
        (N,) int64 cluster labels 0..C-1.
    """
    from scipy.sparse import coo_matrix  # scipy.sparse is slow to import: on first use
    from scipy.sparse.csgraph import connected_components

    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    cells = np.floor(points / voxel_m).astype(np.int64)
    cells -= cells.min(axis=0) - 1
    span = cells.max(axis=0) + 2
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    unique, inverse = np.unique(keys, return_inverse=True)
    offsets = (_HALF_NEIGHBOURS[:, 0] * span[1] + _HALF_NEIGHBOURS[:, 1]) * span[2] + (
        _HALF_NEIGHBOURS[:, 2]
    )
    rows, cols = [], []
    for off in offsets:
        target = unique + off
        pos = np.searchsorted(unique, target)
        pos[pos == unique.size] = 0
        hit = unique[pos] == target
        rows.append(np.flatnonzero(hit))
        cols.append(pos[hit])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(r.size, dtype=np.int8), (r, c)), shape=(unique.size,) * 2)
    _, voxel_label = connected_components(graph, directed=False)
    return voxel_label[inverse].astype(np.int64)


def range_adaptive_clusters(
    points: np.ndarray,
    voxel_m: float,
    reference_m: float = 10.0,
    min_m: float = 0.2,
    max_m: float = 0.8,
) -> np.ndarray:
    """Cluster (N, 3) sensor-frame points (z forward) with a voxel that grows with range as
    the beam spacing does: ``v(r) = clip(voxel_m * r / reference_m, min_m, max_m)``.

    The points are warped to (azimuth, elevation, range) coordinates in which one unit is
    ``v(r)`` metres at range r, across and along the line of sight, and clustered once with
    unit voxels.
    """
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    horizontal = np.sqrt(x * x + z * z)
    r = np.maximum(np.sqrt(horizontal * horizontal + y * y), 1e-3)
    v = np.clip(voxel_m * r / reference_m, min_m, max_m)
    r1, r2 = reference_m * min_m / voxel_m, reference_m * max_m / voxel_m
    k = reference_m / voxel_m
    # rho = integral of dr / v(r): linear below r1 and above r2, logarithmic between.
    rho = np.where(
        r < r1,
        r / min_m,
        np.where(
            r < r2,
            r1 / min_m + k * np.log(np.maximum(r, r1) / r1),
            r1 / min_m + k * np.log(r2 / r1) + (r - r2) / max_m,
        ),
    )
    scale = r / v
    warped = np.stack([np.arctan2(x, z) * scale, np.arctan2(y, horizontal) * scale, rho], 1)
    return voxel_clusters(warped, 1.0)
