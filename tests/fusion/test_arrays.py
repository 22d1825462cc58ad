"""The fusion's array kernels give exactly the numbers of the plain numpy forms."""

from __future__ import annotations

import numpy as np

from lidarcam.fusion.arrays import median, percentile_linear, row_norms, take_rows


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
        assert median(values) == np.median(values), n
    # other dtypes: numpy's own result (its promotion rules)
    single = rng.normal(0, 1, 50).astype(np.float32)
    assert percentile_linear(single, 40) == float(np.percentile(single, 40))
    assert median(single) == float(np.median(single))
