"""The fusion's array kernels give exactly the numbers of the plain numpy forms."""

from __future__ import annotations

import numpy as np

from lidarcam.fusion.arrays import column_median, percentile_linear, row_norms, take_rows


def test_take_rows_and_row_norms_equal_the_plain_forms(rng):
    points = rng.normal(0, 30, (500, 3))
    index = rng.integers(0, 500, 80)
    mask = rng.random(500) < 0.3
    np.testing.assert_array_equal(take_rows(points, index), points[index])
    np.testing.assert_array_equal(take_rows(points, mask), points[mask])
    np.testing.assert_array_equal(take_rows(points[:, :2], index), points[index, :2])
    assert take_rows(points, index).flags.c_contiguous
    assert np.array_equal(row_norms(points), np.sqrt((points**2).sum(axis=1)))  # bit for bit
    assert row_norms(np.zeros((0, 3))).shape == (0,)


def test_percentile_linear_is_numpys_percentile_bit_for_bit(rng):
    for n in [*range(1, 30), 257, 4000]:
        values = rng.normal(0, rng.uniform(0.01, 100), n)
        if n % 3 == 0:
            values = np.round(values, 1)  # ties
        for q in (0, 2, 10, 40, 50, 90, 98, 100, 33.3):
            assert percentile_linear(values, q) == np.percentile(values, q), (n, q)
        everything = np.arange(n)
        assert column_median(values[:, None], everything, 0) == np.median(values), n
    # other dtypes: numpy's own result (its promotion rules)
    single = rng.normal(0, 1, 50).astype(np.float32)
    assert percentile_linear(single, 40) == float(np.percentile(single, 40))


def test_compiled_kernels_equal_the_plain_forms(rng):
    """range_spread, column_median, xyz_rows, reference_points: the numbers of numpy."""
    from lidarcam.fusion.arrays import NO_PLANE, range_spread, reference_points, xyz_rows
    from lidarcam.geometry import make_transform, rotation_from_rpy, transform_points

    for n in [1, 2, 3, 7, 20, 257, 3000]:
        points = rng.normal(0, 20, (n, 3))
        if n % 2:
            points = np.round(points, 1)  # ties
        r = row_norms(points)
        expected = percentile_linear(r, 90) - percentile_linear(r, 10)
        assert range_spread(points, 10.0, 90.0) == expected, n
        rows = rng.integers(0, n, max(1, n // 2))
        assert column_median(points, rows, 2) == np.median(points[rows, 2]), n
    cloud = rng.normal(0, 20, (400, 4)).astype(np.float32)
    index = rng.integers(0, 400, 150)
    np.testing.assert_array_equal(xyz_rows(cloud, index), cloud[index, :3])
    T = make_transform(rotation_from_rpy(0.1, -0.2, 0.3), [0.5, -1.0, 2.0])
    origin = np.array([0.1, 0.2, 0.3])
    kept, P, centred = reference_points(cloud, index, T, origin, NO_PLANE, 0.0)
    np.testing.assert_array_equal(kept, np.arange(index.size))
    np.testing.assert_array_equal(P, transform_points(T, cloud[index, :3]))
    np.testing.assert_array_equal(centred, P - origin)
    plane = np.array([0.0, 0.0, 1.0, 1.5])  # ground: z + 1.5 < 0.2
    kept, P, _ = reference_points(cloud, index, T, origin, plane, 0.2)
    above = np.flatnonzero(cloud[index, 2].astype(np.float64) + 1.5 >= 0.2)
    np.testing.assert_array_equal(kept, above)
    np.testing.assert_array_equal(P, transform_points(T, cloud[index[above], :3]))


def test_box_candidates_from_the_union_sorted_once(rng):
    """A box's candidates from the union of the boxes sorted by u once are the points in the
    box in the stable order of u (whole pixels: many ties)."""
    from lidarcam.fusion.arrays import box_candidates, in_any_box, ties_in_index_order

    u = rng.integers(0, 300, 5000).astype(np.float64)
    v = rng.uniform(0, 200, 5000)
    boxes = np.array([[10.0, 20.0, 80.0, 90.0], [50.0, 0.0, 120.0, 60.0], [250.0, 150, 299, 199]])
    union = in_any_box(u, v, boxes)
    inside = [(u >= b[0]) & (u < b[2]) & (v >= b[1]) & (v <= b[3]) for b in boxes]
    np.testing.assert_array_equal(union, np.flatnonzero(np.any(inside, axis=0)))
    by_u = ties_in_index_order(union, u[union], np.argsort(u[union]))
    for b, mask in zip(boxes, inside, strict=True):
        idx = np.flatnonzero(mask)
        expected = idx[np.argsort(u[idx], kind="stable")]
        np.testing.assert_array_equal(box_candidates(by_u, u[by_u], v, b), expected)
    assert in_any_box(u, v, np.zeros((0, 4))).size == 0
