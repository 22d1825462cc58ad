"""Euclidean clustering on a voxel grid: connected components of occupied voxels.

Linear in the number of points (a lookup table over the occupied cells' bounding grid, 13
look-ups per voxel, union by pointer jumping), so a full frame clusters in about a
millisecond; two points join when their voxels touch (26-neighbourhood), i.e. points closer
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
        (N,) int64 cluster labels 0..C-1, numbered in the order of each cluster's first
        voxel (voxels ordered by x, then y, then z index).
    """
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return _cell_clusters([points[:, i] / voxel_m for i in range(3)])


DENSE_CELLS = 4_000_000  # up to this many cells in the bounding grid: a lookup table


def _cell_clusters(scaled: list[np.ndarray]) -> np.ndarray:
    """:func:`voxel_clusters` of points given as three (N,) coordinate arrays in voxel units."""
    cols = []
    for c in scaled:
        cell = np.floor(c).astype(np.int64)
        cols.append(cell - (cell.min() - 1))  # a free cell on both sides of the occupied ones
    span = [int(c.max()) + 2 for c in cols]
    keys = (cols[0] * span[1] + cols[1]) * span[2] + cols[2]
    offsets = (_HALF_NEIGHBOURS[:, 0] * span[1] + _HALF_NEIGHBOURS[:, 1]) * span[2] + (
        _HALF_NEIGHBOURS[:, 2]
    )
    size = span[0] * span[1] * span[2]
    if size <= DENSE_CELLS:
        # The occupied cells (sorted keys) and each cell's voxel number by a lookup table.
        occupied = np.zeros(size, dtype=bool)
        occupied[keys] = True
        unique = np.flatnonzero(occupied)
        table = np.full(size, -1, dtype=np.int32)
        table[unique] = np.arange(unique.size, dtype=np.int32)
        neighbour = table[(unique[None, :] + offsets[:, None]).ravel()]  # (13 V,), -1: free
        hit = np.flatnonzero(neighbour >= 0)
        rows = hit % unique.size
        cols_ = neighbour[hit].astype(np.int64)
        inverse = table[keys]
    else:  # a sparse grid: sorted keys and binary searches
        unique, inverse = np.unique(keys, return_inverse=True)
        found_rows, found_cols = [], []
        for off in offsets:
            target = unique + off
            pos = np.searchsorted(unique, target)
            pos[pos == unique.size] = 0
            hit = unique[pos] == target
            found_rows.append(np.flatnonzero(hit))
            found_cols.append(pos[hit])
        rows, cols_ = np.concatenate(found_rows), np.concatenate(found_cols)
    return _components(unique.size, rows, cols_)[inverse]


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) int64 connected-component labels of the graph with nodes 0..n-1 and edges
    (a[i], b[i]), numbered in the order of each component's smallest node.

    Union by pointer jumping: every edge hooks the larger of its two roots onto the smaller,
    then paths are compressed, until no edge joins two roots; each root is then its
    component's smallest node."""
    parent = np.arange(n)
    while True:
        pa, pb = parent[a], parent[b]
        apart = pa != pb
        if not apart.any():
            break
        a, b, pa, pb = a[apart], b[apart], pa[apart], pb[apart]  # joined edges stay joined
        np.minimum.at(parent, np.maximum(pa, pb), np.minimum(pa, pb))
        while True:
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
    roots = parent == np.arange(n)
    return (np.cumsum(roots) - 1)[parent]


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
    x, y, z = (np.ascontiguousarray(points[:, i]) for i in range(3))
    horizontal = np.sqrt(x * x + z * z)
    r = np.maximum(np.sqrt(horizontal * horizontal + y * y), 1e-3)
    v = np.minimum(np.maximum(voxel_m * r / reference_m, min_m), max_m)  # np.clip's values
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
    return _cell_clusters([np.arctan2(x, z) * scale, np.arctan2(y, horizontal) * scale, rho])
