"""Euclidean clustering on a voxel grid: connected components of occupied voxels.

Linear in the number of points (a sort and 13 searches), so a full frame clusters in a few
milliseconds; two points join when their voxels touch (26-neighbourhood), i.e. points closer
than one voxel always join and points farther than two voxel diagonals never do.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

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
