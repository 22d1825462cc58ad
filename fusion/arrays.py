"""Small array kernels of the fusion's hot path, bit-for-bit equal to the plain numpy forms.

On this numpy, ``A[idx]`` on an (N, C) array is 3-6x slower than ``np.take(A, idx, axis=0)``,
``(A ** 2).sum(axis=1)`` on (N, 3) ~10x slower than adding the three squared columns, and
``np.percentile`` of a few thousand values spends most of its time outside the partition it
needs. The functions here give the same numbers (tests compare them bit for bit) faster.
"""

from __future__ import annotations

import numpy as np


def take_rows(array: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``array[index]`` for an (N, ...) array and (K,) integer (or bool) index, as a new
    contiguous array (a gather, so exactly the same values)."""
    if index.dtype == bool:
        return np.compress(index, array, axis=0)
    return np.take(array, index, axis=0)


def row_norms(points: np.ndarray) -> np.ndarray:
    """(N,) Euclidean norms of (N, 3) rows: ``np.sqrt((points ** 2).sum(axis=1))``, same
    values (the three squares are added in the same order)."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return np.sqrt(x * x + y * y + z * z)


def percentile_linear(values: np.ndarray, q: float) -> float:
    """``np.percentile(values, q)`` (default linear method) of a non-empty 1-D float64 array
    of finite values, ``q`` in [0, 100]: the same value, by one ``np.partition``.

    Other dtypes go to ``np.percentile`` itself (its promotion rules differ per dtype)."""
    a = np.asarray(values)
    if a.dtype != np.float64 or a.ndim != 1 or a.size == 0:
        return float(np.percentile(a, q))
    n = a.size
    quantile = q / 100
    virtual = (n - 1) * quantile  # numpy's virtual index of the linear method
    if virtual >= n - 1:
        lo = hi = n - 1
        gamma = virtual + 1  # numpy takes the last element twice: weight irrelevant
    elif virtual < 0:
        lo = hi = 0
        gamma = virtual
    else:
        lo = int(np.floor(virtual))
        hi = lo + 1
        gamma = virtual - lo
    part = np.partition(a, lo)
    below = part[lo]
    above = part[lo + 1 :].min() if hi != lo else below
    diff = above - below
    if gamma >= 0.5:
        return float(above - diff * (1 - gamma))
    return float(below + diff * gamma)


def median(values: np.ndarray) -> float:
    """``np.median(values)`` of a non-empty 1-D float64 array of finite values: the same
    value (the middle one, or the mean of the two middle ones), by one partition."""
    a = np.asarray(values)
    if a.dtype != np.float64 or a.ndim != 1 or a.size == 0:
        return float(np.median(a))
    k = a.size // 2
    part = np.partition(a, k)
    if a.size % 2:
        return float(part[k])
    return float((part[:k].max() + part[k]) / 2.0)
