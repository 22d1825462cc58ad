"""The compiled clustering against the numpy implementation it replaced (kept here): the same
labels, numbering included, on random clouds and on the edge cases the kernels handle."""

from __future__ import annotations

import numpy as np
import pytest

import lidarcam.fusion.clusters as clusters
from lidarcam.errors import DataError
from lidarcam.fusion.clusters import range_adaptive_clusters, voxel_clusters

# --- the numpy implementation of lidarcam.fusion.clusters before it was compiled ---------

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
_DENSE_CELLS = 4_000_000


def reference_voxel_clusters(points, voxel_m):
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return _cell_clusters([points[:, i] / voxel_m for i in range(3)])


def _cell_clusters(scaled, dense_cells=_DENSE_CELLS):
    cols = []
    for c in scaled:
        cell = np.floor(c).astype(np.int64)
        cols.append(cell - (cell.min() - 1))
    span = [int(c.max()) + 2 for c in cols]
    keys = (cols[0] * span[1] + cols[1]) * span[2] + cols[2]
    offsets = (_HALF_NEIGHBOURS[:, 0] * span[1] + _HALF_NEIGHBOURS[:, 1]) * span[2] + (
        _HALF_NEIGHBOURS[:, 2]
    )
    size = span[0] * span[1] * span[2]
    if size <= dense_cells:
        occupied = np.zeros(size, dtype=bool)
        occupied[keys] = True
        unique = np.flatnonzero(occupied)
        table = np.full(size, -1, dtype=np.int32)
        table[unique] = np.arange(unique.size, dtype=np.int32)
        neighbour = table[(unique[None, :] + offsets[:, None]).ravel()]
        hit = np.flatnonzero(neighbour >= 0)
        rows = hit % unique.size
        cols_ = neighbour[hit].astype(np.int64)
        inverse = table[keys]
    else:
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


def _components(n, a, b):
    parent = np.arange(n)
    while True:
        pa, pb = parent[a], parent[b]
        apart = pa != pb
        if not apart.any():
            break
        a, b, pa, pb = a[apart], b[apart], pa[apart], pb[apart]
        np.minimum.at(parent, np.maximum(pa, pb), np.minimum(pa, pb))
        while True:
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
    roots = parent == np.arange(n)
    return (np.cumsum(roots) - 1)[parent]


def reference_range_adaptive_clusters(points, voxel_m, reference_m=10.0, min_m=0.2, max_m=0.8):
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    x, y, z = (np.ascontiguousarray(points[:, i]) for i in range(3))
    horizontal = np.sqrt(x * x + z * z)
    r = np.maximum(np.sqrt(horizontal * horizontal + y * y), 1e-3)
    v = np.minimum(np.maximum(voxel_m * r / reference_m, min_m), max_m)
    r1, r2 = reference_m * min_m / voxel_m, reference_m * max_m / voxel_m
    k = reference_m / voxel_m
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


# --- random clouds -------------------------------------------------------------------------


def random_cloud(rng, n_blobs=None, centre_range=20.0):
    """Blobs of varied size and spread (some of one point), some points duplicated, some
    snapped to the 0.25 m lattice (exactly on cell boundaries for voxels 0.25 and 0.5)."""
    n_blobs = int(rng.integers(1, 25)) if n_blobs is None else n_blobs
    parts = [
        rng.uniform(-centre_range, centre_range, 3)
        + rng.normal(0, rng.uniform(0.05, 1.5), (int(rng.integers(1, 400)), 3))
        for _ in range(n_blobs)
    ]
    points = np.vstack(parts)
    dup = rng.choice(len(points), size=len(points) // 10, replace=True)
    points = np.vstack([points, points[dup]])
    snap = rng.random(len(points)) < 0.2
    points[snap] = np.round(points[snap] * 4) / 4
    return points[rng.permutation(len(points))]


@pytest.mark.parametrize("dense_per_point", [0, 64, 4096])  # sorted keys; bitmap if small; bitmap
def test_voxel_clusters_match_the_numpy_implementation(rng, monkeypatch, dense_per_point):
    monkeypatch.setattr(clusters, "DENSE_CELLS_PER_POINT", dense_per_point)
    for trial in range(60):
        points = random_cloud(rng)
        voxel = (0.25, 0.5, 0.3, 0.07, 1.0)[trial % 5]
        expected = reference_voxel_clusters(points, voxel)
        assert np.array_equal(voxel_clusters(points, voxel), expected), trial


@pytest.mark.parametrize("dense_per_point", [0, 64, 4096])
def test_range_adaptive_clusters_match_the_numpy_implementation(rng, monkeypatch, dense_per_point):
    """Sensor-frame clouds (z forward) at 0-80 m: below r1 (linear), between (logarithmic)
    and past r2 (linear), behind the sensor, and at the origin (r clipped to 1 mm)."""
    monkeypatch.setattr(clusters, "DENSE_CELLS_PER_POINT", dense_per_point)
    for trial in range(60):
        points = random_cloud(rng, centre_range=40.0)
        points[:, 2] += 30.0
        if trial % 7 == 0:
            points[: min(5, len(points))] = 0.0  # at the sensor
        settings = ((0.22, 10.0, 0.2, 0.8), (0.3, 12.0, 0.1, 1.2), (0.22, 10.0, 0.2, 0.8))
        args = settings[trial % 3]
        expected = reference_range_adaptive_clusters(points, *args)
        assert np.array_equal(range_adaptive_clusters(points, *args), expected), trial


def test_edge_cases_match_the_numpy_implementation():
    one = np.array([[1.0, -2.0, 3.0]])
    assert voxel_clusters(one, 0.2).tolist() == [0]
    assert range_adaptive_clusters(one, 0.22).tolist() == [0]
    same = np.repeat(one, 7, axis=0)  # one voxel, many points
    assert voxel_clusters(same, 0.2).tolist() == [0] * 7
    # Two points on either side of a cell boundary, one voxel apart or two.
    pair = np.array([[-0.2, 0.0, 0.0], [0.0, 0.0, 0.0], [0.4, 0.0, 0.0]])
    assert voxel_clusters(pair, 0.2).tolist() == reference_voxel_clusters(pair, 0.2).tolist()
    assert voxel_clusters(pair, 0.2).tolist() == [0, 0, 1]
    # Negative coordinates only; a diagonal chain (corner neighbours) and its broken copy.
    chain = -np.array([[i, i, i] for i in range(6)], dtype=float) * 0.2 - 50.0
    broken = np.vstack([chain[:3], chain[4:]])
    assert voxel_clusters(chain, 0.2).tolist() == [0] * 6
    assert voxel_clusters(broken, 0.2).tolist() == reference_voxel_clusters(broken, 0.2).tolist()
    assert len(set(voxel_clusters(broken, 0.2).tolist())) == 2


def test_a_sparse_grid_and_many_sort_passes(rng):
    """Clusters kilometres apart on 5 cm voxels: a bounding grid of ~5e14 cells (no bitmap;
    keys of ~49 bits, five radix passes), labels as by the numpy implementation's search."""
    centres = rng.uniform(-2000, 2000, (8, 3))
    points = np.vstack([c + rng.normal(0, 0.1, (50, 3)) for c in centres])
    expected = reference_voxel_clusters(points, 0.05)
    assert np.array_equal(voxel_clusters(points, 0.05), expected)
    assert len(set(expected.tolist())) >= 8


def test_float32_points_keep_float32_cells():
    """float32 points are divided in float32, as numpy does: 0.7 / 0.1 is cell 7 in float32
    (two cells from 0.55's cell 5: apart) and cell 6 in float64 (touching: joined)."""
    p32 = np.array([[0.55, 0.0, 0.0], [0.7, 0.0, 0.0]], dtype=np.float32)
    assert voxel_clusters(p32, 0.1).tolist() == [0, 1]
    assert reference_voxel_clusters(p32, 0.1).tolist() == [0, 1]
    assert voxel_clusters(p32.astype(np.float64), 0.1).tolist() == [0, 0]
    assert voxel_clusters(p32, np.float64(0.1)).tolist() == [0, 0]  # a float64 voxel: float64
    rng = np.random.default_rng(7)
    cloud = random_cloud(rng).astype(np.float32)
    assert np.array_equal(voxel_clusters(cloud, 0.3), reference_voxel_clusters(cloud, 0.3))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates_are_a_data_error(bad):
    points = np.array([[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [0.0, 1.0, 10.0]])
    points[1, 2] = bad
    with pytest.raises(DataError, match=r"shape \(3, 3\) have non-finite"):
        voxel_clusters(points, 0.2)
    with pytest.raises(DataError, match=r"shape \(3, 3\) have non-finite"):
        range_adaptive_clusters(points, 0.22)


def test_cells_beyond_int64_keys_are_a_data_error():
    """Cell indices past +-2**61, or a bounding grid of 2**62 cells or more: a DataError,
    not wrapped keys (the grid of the second cloud has ~1e21 cells)."""
    with pytest.raises(DataError, match="span"):
        voxel_clusters(np.array([[0.0, 0.0, 0.0], [1e16, 0.0, 0.0]]), 1e-3)
    with pytest.raises(DataError, match="span"):
        voxel_clusters(np.array([[0.0, 0.0, 0.0], [1e4, 1e4, 1e4]]), 1e-3)
    ok = np.array([[0.0, 0.0, 0.0], [1e4, 1e4, 0.0]])  # ~1e14 cells: sorted keys
    assert voxel_clusters(ok, 1e-3).tolist() == [0, 1]
