"""The compiled loops of the L-shape fit give numpy's numbers: the same sums (bit for bit, so
the same best heading), the same order statistics, the same heading tables; and the edge
cases the kernels rely on (few points, float32 input, a quantile out of range)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion import shape
from lidarcam.fusion.arrays import numpy_sum
from lidarcam.fusion.priors import class_prior
from lidarcam.fusion.shape import ground_basis, heading_spread, object_box

CAR = class_prior("Car")
BASIS = ground_basis(np.array([0.0, 0.0, 1.0]))


def closeness_numpy(q0, q1, cos, sin):
    """The criterion as numpy computes it (the implementation the kernel replaced)."""
    c1 = cos[:, None] * q0 + sin[:, None] * q1
    c2 = cos[:, None] * q1 - sin[:, None] * q0
    d1 = np.minimum(c1.max(axis=1)[:, None] - c1, c1 - c1.min(axis=1)[:, None])
    d2 = np.minimum(c2.max(axis=1)[:, None] - c2, c2 - c2.min(axis=1)[:, None])
    np.minimum(d1, d2, out=d1)
    np.maximum(d1, 0.05, out=d1)
    return (1.0 / d1).sum(axis=1)


def l_shape(rng, n, dtype=np.float64):
    """A car's rear and side seen at a random heading and range, 2 cm noise: (x, y)."""
    heading, corner = rng.uniform(0, np.pi / 2), rng.uniform(5, 40, 2)
    t = rng.uniform(0, 1, n)
    rear = rng.uniform(0, 1, n) < 0.4
    local = np.where(rear[:, None], np.c_[np.zeros(n), 1.6 * t], np.c_[3.9 * t, np.zeros(n)])
    c, s = np.cos(heading), np.sin(heading)
    xy = corner + local @ np.array([[c, s], [-s, c]]) + rng.normal(0, 0.02, (n, 2))
    return xy[:, 0].astype(dtype).copy(), xy[:, 1].astype(dtype).copy()


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_sums_are_numpys_to_the_last_bit(dtype):
    rng = np.random.default_rng(5)
    for n in [*range(1, 700), 1023, 1024, 1025, 4099, 20000]:
        a = rng.normal(0, 10, n).astype(dtype) ** 3  # mixed signs and magnitudes
        assert numpy_sum(a) == a.sum(), n


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_criterion_and_its_best_heading_are_numpys(dtype):
    """On random L-shapes of every size the fit meets (1 to 319 picked points), the kernel's
    criterion equals numpy's bit for bit at every heading, so its argmax is numpy's."""
    rng = np.random.default_rng(11)
    if dtype is np.float64:
        tables = [(shape._COARSE_COS, shape._COARSE_SIN), (shape._FINE_COS[7], shape._FINE_SIN[7])]
    else:
        tables = [(shape._SPREAD_COS, shape._SPREAD_SIN)]
    for n in [1, 2, 3, 7, 8, 20, 129, 160, 161, 255, 256, 319] + list(rng.integers(3, 320, 40)):
        q0, q1 = l_shape(rng, int(n), dtype)
        for cos, sin in tables:
            expected = closeness_numpy(q0, q1, cos, sin)
            got = shape._closeness(q0, q1, cos, sin)
            assert got.dtype == dtype
            np.testing.assert_array_equal(got, expected)
            assert np.argmax(got) == np.argmax(expected)


def test_the_fine_heading_tables_are_what_numpy_computes_per_search():
    for i, coarse in enumerate(shape._COARSE):
        fine = coarse + shape._FINE
        np.testing.assert_array_equal(shape._FINE_COS[i], np.cos(fine))
        np.testing.assert_array_equal(shape._FINE_SIN[i], np.sin(fine))
        assert shape._HEADINGS[i] == [float(np.mod(f, np.pi / 2)) for f in fine]


def partition_ends(a, k):
    p = np.partition(a, (k, a.size - 1 - k))
    return p[k], p[a.size - 1 - k]


def test_the_ends_are_exact_order_statistics():
    """Quickselect and the thresholded path (n >= 512) against np.partition: random, sorted,
    reversed, heavy ties, a constant array; k from 0 to past the middle."""
    rng = np.random.default_rng(2)
    for trial in range(1500):
        n = int(rng.integers(1, 5000))
        kind = trial % 5
        a = rng.normal(0, 1, n)
        if kind == 1:
            a = np.sort(a)
        elif kind == 2:
            a = np.sort(a)[::-1].copy()
        elif kind == 3:
            a = rng.integers(0, 4, n).astype(float)
        elif kind == 4:
            a = np.full(n, 1.25)
        k = int((0.02 if trial % 2 else rng.uniform(0, 0.7)) * (n - 1))
        assert shape._ends(a.copy(), k) == partition_ends(a, k), (trial, n, k)


def test_the_ends_fall_back_when_the_sample_misleads():
    """The sampled values are the smallest and largest of all: the thresholds hold fewer
    than k + 1 values, and the whole array is searched instead."""
    rng = np.random.default_rng(4)
    n = 2585
    a = rng.uniform(1.0, 2.0, n)
    sampled = a[:: n // 128]
    sampled[:] = np.where(np.arange(sampled.size) % 2, -5.0, 5.0) + rng.uniform(0, 1, sampled.size)
    a[:: n // 128] = sampled
    k = int(0.02 * (n - 1))
    assert shape._ends(a.copy(), k) == partition_ends(a, k)


def test_few_points_and_float32_points():
    rng = np.random.default_rng(8)
    one = np.array([[12.0, -3.0, -1.0]])
    centre, distance = object_box(one, CAR, BASIS, -1.7)
    # one point: its own range; the box's top is at the point (its bottom a class height down)
    assert np.isfinite(centre).all() and distance == pytest.approx(np.linalg.norm(one[0]))
    two = np.array([[12.0, -3.0, -1.0], [12.5, -3.2, -0.5]])
    assert np.isfinite(object_box(two, CAR, BASIS, None)[0]).all()
    x, y = l_shape(rng, 300)
    points = np.c_[x, y, rng.uniform(-1.7, 0.0, 300)]
    single = points.astype(np.float32)
    # float32 points are widened to float64 before anything is computed: the same box
    centre32, d32 = object_box(single, CAR, BASIS, -1.7)
    centre64, d64 = object_box(single.astype(np.float64), CAR, BASIS, -1.7)
    np.testing.assert_array_equal(centre32, centre64)
    assert d32 == d64
    assert heading_spread(single, BASIS, CAR) == heading_spread(single.astype(float), BASIS, CAR)
    assert heading_spread(points[:3], BASIS, CAR) >= 0.0  # the fewest it fits


def test_a_quantile_out_of_range_is_a_config_error():
    points = np.c_[np.full(30, 10.0), np.linspace(-1, 1, 30), np.zeros(30)]
    with pytest.raises(ConfigError, match=r"quantile: expected a number in \[0, 1\], got 1.5"):
        object_box(points, CAR, BASIS, None, quantile=1.5)
    with pytest.raises(ConfigError, match=r"quantile: expected a number in \[0, 1\], got -0.1"):
        heading_spread(points, BASIS, CAR, quantile=-0.1)


def test_nan_points_are_a_data_error_before_any_kernel():
    points = np.c_[np.full(30, 10.0), np.linspace(-1, 1, 30), np.zeros(30)]
    points[4, 1] = np.nan
    with pytest.raises(DataError, match="1 points have NaN/inf coordinates"):
        heading_spread(points, BASIS, CAR)


def test_the_kernels_load_from_the_disk_cache():
    """numba's cache segfaults on reloading a recursive function (numba issue 6061): a fresh
    process, which loads what this one compiled, fits a box."""
    points = np.c_[np.linspace(10, 14, 400), np.linspace(2, 3, 400), np.zeros(400)]
    expected = object_box(points, CAR, BASIS, -1.7)[1], heading_spread(points, BASIS, CAR)
    code = (
        "import numpy as np; from lidarcam.fusion.shape import *; from lidarcam.fusion import "
        "class_prior as c; p = np.c_[np.linspace(10, 14, 400), np.linspace(2, 3, 400), "
        "np.zeros(400)]; b = ground_basis(np.array([0.0, 0.0, 1.0])); "
        "print(repr(object_box(p, c('Car'), b, -1.7)[1]), repr(heading_spread(p, b, c('Car'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [repr(v) for v in expected]
