"""Voxel clustering: connected occupied voxels, and the range-adaptive voxel."""

from __future__ import annotations

import numpy as np

from lidarcam.fusion.clusters import range_adaptive_clusters, voxel_clusters


def blob(rng, centre, n=200, spread=0.1):
    return np.asarray(centre) + rng.normal(0, spread, (n, 3))


def test_two_separate_blobs_are_two_clusters(rng):
    points = np.vstack([blob(rng, (0, 0, 10)), blob(rng, (3, 0, 10))])
    labels = voxel_clusters(points, 0.3)
    assert labels.dtype == np.int64 and labels.shape == (400,)
    assert len(set(labels[:200])) == 1 and len(set(labels[200:])) == 1
    assert labels[0] != labels[200]


def test_neighbouring_voxels_join_and_far_ones_do_not():
    line = np.column_stack([np.arange(0, 2.0, 0.25), np.zeros(8), np.zeros(8)])
    assert len(set(voxel_clusters(line, 0.3).tolist())) == 1  # steps < one voxel
    pair = np.array([[0.0, 0.0, 0.0], [0.7, 0.7, 0.7]])  # more than two voxel diagonals
    assert len(set(voxel_clusters(pair, 0.2).tolist())) == 2
    assert voxel_clusters(np.zeros((0, 3)), 0.2).shape == (0,)


def test_labels_are_compact_and_order_free(rng):
    points = np.vstack([blob(rng, (x, 0, 10), 50) for x in (0, 2, 4, 6)])
    labels = voxel_clusters(points, 0.3)
    assert sorted(set(labels.tolist())) == [0, 1, 2, 3]
    perm = rng.permutation(len(points))
    again = voxel_clusters(points[perm], 0.3)
    # Same partition: a bijection between the label sets.
    assert len(set(zip(labels[perm].tolist(), again.tolist(), strict=True))) == 4


def test_the_voxel_grows_with_range():
    """0.6 m apart: split at 5 m (voxel 0.2 m), joined at 40 m (voxel 0.8 m)."""
    near = np.array([[0.0, 0.0, 5.0], [0.6, 0.0, 5.0]])
    far = np.array([[0.0, 0.0, 40.0], [0.6, 0.0, 40.0]])
    assert len(set(range_adaptive_clusters(near, 0.22).tolist())) == 2
    assert len(set(range_adaptive_clusters(far, 0.22).tolist())) == 1
    along = np.array([[0.0, 0.0, 40.0], [0.0, 0.0, 40.5]])  # along the line of sight
    assert len(set(range_adaptive_clusters(along, 0.22).tolist())) == 1
    assert range_adaptive_clusters(np.zeros((0, 3)), 0.22).shape == (0,)


def _scipy_reference(points, voxel_m):
    """The sparse-graph clustering (scipy's connected components) the fast path replaced."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    cells = np.floor(points / voxel_m).astype(np.int64)
    unique, inverse = np.unique(cells, axis=0, return_inverse=True)
    index = {tuple(c): i for i, c in enumerate(unique.tolist())}
    rows, cols = [], []
    for i, c in enumerate(unique.tolist()):
        for d in np.ndindex(3, 3, 3):
            j = index.get((c[0] + d[0] - 1, c[1] + d[1] - 1, c[2] + d[2] - 1))
            if j is not None:
                rows.append(i)
                cols.append(j)
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(unique),) * 2)
    return connected_components(graph, directed=False)[1][inverse.ravel()]


def test_labels_match_scipys_components_numbering_on_both_grids(rng, monkeypatch):
    """Same labels (and numbering: by each cluster's first voxel in x, y, z order) as scipy's
    connected components, with the bitmap of the grid and with the sorted keys."""
    import lidarcam.fusion.clusters as clusters

    points = np.vstack(
        [blob(rng, rng.uniform(-5, 5, 3), int(rng.integers(1, 60)), 0.3) for _ in range(12)]
    )
    expected = _scipy_reference(points, 0.3)
    assert np.array_equal(voxel_clusters(points, 0.3), expected)
    monkeypatch.setattr(clusters, "DENSE_CELLS_PER_POINT", 0)  # force the sorted keys
    assert np.array_equal(voxel_clusters(points, 0.3), expected)
