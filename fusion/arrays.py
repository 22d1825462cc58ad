"""Small array kernels of the fusion's hot path, bit-for-bit equal to the plain numpy forms
(some compiled: :mod:`lidarcam.jit`).

On this numpy, ``A[idx]`` on an (N, C) array is 3-6x slower than ``np.take(A, idx, axis=0)``,
``(A ** 2).sum(axis=1)`` on (N, 3) ~10x slower than adding the three squared columns, and
``np.percentile`` of a few thousand values spends most of its time outside the partition it
needs. The functions here give the same numbers (tests compare them bit for bit) faster.
"""

from __future__ import annotations

import numpy as np

from lidarcam.jit import njit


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
    lo, hi, gamma = _linear_index(a.size, float(q))
    part = np.partition(a, lo)  # numpy's introselect: faster than ours on large arrays
    below = part[lo]
    above = part[lo + 1 :].min() if hi != lo else below
    return float(_linear_value(below, above, gamma))


@njit
def xyz_rows(cloud, index):
    """``cloud[index, :3]`` as a new contiguous (K, 3) array of the cloud's type."""
    out = np.empty((index.size, 3), cloud.dtype)
    for j in range(index.size):
        i = index[j]
        out[j, 0], out[j, 1], out[j, 2] = cloud[i, 0], cloud[i, 1], cloud[i, 2]
    return out


@njit
def in_box_indices(u, v, x1, y1, x2, y2):
    """The indices of the pixels with ``x1 <= u < x2``, ``y1 <= v <= y2``, in order."""
    idx = np.empty(u.size, np.int64)
    m = 0
    for i in range(u.size):
        if u[i] >= x1 and u[i] < x2 and v[i] >= y1 and v[i] <= y2:
            idx[m] = i
            m += 1
    return idx[:m]


@njit
def ties_in_index_order(idx, values, order):
    """``idx[order]`` where ``order`` sorts ``values`` (any sort), with each run of equal
    values put in the order of ``idx`` (increasing): the stable sort's result."""
    out = idx[order]
    start = 0
    for j in range(1, out.size + 1):
        if j == out.size or values[order[j]] != values[order[start]]:
            for a in range(start + 1, j):  # insertion sort of the (short) run
                x = out[a]
                b = a - 1
                while b >= start and out[b] > x:
                    out[b + 1] = out[b]
                    b -= 1
                out[b + 1] = x
            start = j
    return out


NO_PLANE = np.array([0.0, 0.0, 0.0, np.inf])  # every point infinitely above it: no ground


@njit
def reference_points(cloud, rows, T, origin, plane, clearance):
    """The rows of the (N, >=3) LiDAR ``cloud`` that are not ground (``plane`` [a, b, c, e]:
    ``a x + b y + c z + e < clearance`` is ground, as :func:`ground_mask`), moved to the
    reference frame by ``T`` (float64, as ``transform_points``): (positions in ``rows`` (M,),
    P (M, 3), P - ``origin`` (M, 3))."""
    k = rows.size
    kept = np.empty(k, np.int64)
    P = np.empty((k, 3))
    centred = np.empty((k, 3))
    m = 0
    for j in range(k):
        i = rows[j]
        x, y, z = np.float64(cloud[i, 0]), np.float64(cloud[i, 1]), np.float64(cloud[i, 2])
        if x * plane[0] + y * plane[1] + z * plane[2] + plane[3] < clearance:
            continue
        kept[m] = j
        for c in range(3):
            P[m, c] = x * T[c, 0] + y * T[c, 1] + z * T[c, 2] + T[c, 3]
            centred[m, c] = P[m, c] - origin[c]
        m += 1
    return kept[:m], P[:m], centred[:m]


@njit
def reference_points_into(P, at, cloud, rows, T, origin):
    """:func:`reference_points` of ``cloud[rows]`` (no ground test) written into the rows
    ``at`` of ``P`` ((N, 3) float64); returns the (K, 3) points minus ``origin``."""
    centred = np.empty((rows.size, 3))
    for j in range(rows.size):
        i = rows[j]
        x, y, z = np.float64(cloud[i, 0]), np.float64(cloud[i, 1]), np.float64(cloud[i, 2])
        for c in range(3):
            value = x * T[c, 0] + y * T[c, 1] + z * T[c, 2] + T[c, 3]
            P[at[j], c] = value
            centred[j, c] = value - origin[c]
    return centred


@njit
def count_below(values, mask, limit):
    """``np.count_nonzero(values[mask] < limit)`` (``mask`` (N,) bool), in one pass."""
    n = 0
    for i in range(values.size):
        if mask[i] and values[i] < limit:
            n += 1
    return n


@njit
def pixel_extent_area(uv, rows):
    """Area (pixels^2) of the bounding rectangle of the pixels ``uv[rows]`` (K >= 1)."""
    u_lo = u_hi = uv[rows[0], 0]
    v_lo = v_hi = uv[rows[0], 1]
    for i in rows:
        u_lo, u_hi = min(u_lo, uv[i, 0]), max(u_hi, uv[i, 0])
        v_lo, v_hi = min(v_lo, uv[i, 1]), max(v_hi, uv[i, 1])
    return (u_hi - u_lo) * (v_hi - v_lo)


@njit
def covered_share(k, boxes, rank):
    """Share of box k's area covered by the union of the boxes settled as nearer (16x16
    raster of its area: 16 points per axis from edge to edge). ``boxes`` (B, 4) are every
    box's (x1, y1, x2, y2), ``rank`` their order nearest first; only the nearer boxes that
    touch box k are tested."""
    x1, y1, x2, y2 = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
    near = np.zeros(boxes.shape[0], np.bool_)
    any_near = False
    for j in range(boxes.shape[0]):
        b = boxes[j]
        if rank[j] < rank[k] and b[0] <= x2 and b[2] >= x1 and b[1] <= y2 and b[3] >= y1:
            near[j] = True
            any_near = True
    if not any_near:
        return 0.0
    covered = 0
    for a in range(16):
        gy = y1 + (y2 - y1) * (a / 15.0)
        for c in range(16):
            gx = x1 + (x2 - x1) * (c / 15.0)
            for j in range(boxes.shape[0]):
                b = boxes[j]
                if near[j] and gx >= b[0] and gx <= b[2] and gy >= b[1] and gy <= b[3]:
                    covered += 1
                    break
    return covered / 256.0


@njit
def column_median(points, rows, column):
    """``np.median(points[rows, column])`` of a non-empty (K,) index: the same value (the
    middle one, or the mean of the two middle ones), in one compiled call."""
    values = np.empty(rows.size)
    for j in range(rows.size):
        values[j] = points[rows[j], column]
    k = values.size // 2
    middle = select_kth(values, k, 0, values.size - 1)
    if values.size % 2:
        return middle
    return (values[:k].max() + middle) / 2.0


@njit
def block_sum(a, lo, n):
    """Sum of ``a[lo:lo + n]``, n <= 128, as numpy's pairwise sum of a block: sequential below
    8 terms, else eight running sums, combined pairwise, then the remainder."""
    res, i = a.dtype.type(0.0), lo
    if n >= 8:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        for i in range(lo + 8, lo + n - n % 8, 8):
            r0, r1, r2, r3 = r0 + a[i], r1 + a[i + 1], r2 + a[i + 2], r3 + a[i + 3]
            r4, r5, r6, r7 = r4 + a[i + 4], r5 + a[i + 5], r6 + a[i + 6], r7 + a[i + 7]
        res, i = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), lo + n - n % 8
    while i < lo + n:
        res += a[i]
        i += 1
    return res


@njit
def pairwise_sum(a, ranges, sums):
    """Sum of the (N,) array ``a`` in numpy's order (``a.sum()``: blocks of at most 128 terms,
    halved at multiples of 8, left half + right half), so that the criterion's argmax is
    numpy's; scratch ``ranges`` (64, 2) int64, ``sums`` (64,) a's dtype: the halves waiting.
    Iterative: numba's disk cache cannot hold a recursive function (numba issue 6061)."""
    lo, n = 0, a.shape[0]
    if n <= 128:
        return a.dtype.type(0.0) + block_sum(a, lo, n)
    top = -1
    while True:
        while n > 128:  # into the left half; the right half waits on the stack
            half = n // 2 - (n // 2) % 8
            top += 1
            ranges[top, 0], ranges[top, 1] = lo + half, n - half
            n = half
        total = block_sum(a, lo, n)
        while top >= 0 and ranges[top, 1] < 0:  # a right half done: its node is done
            total = sums[top] + total
            top -= 1
        if top < 0:
            return a.dtype.type(0.0) + total
        sums[top] = total  # a left half done: now its right half
        lo, n = ranges[top, 0], ranges[top, 1]
        ranges[top, 1] = -1


@njit
def numpy_sum(a):
    """:func:`pairwise_sum` of ``a`` (numpy's ``a.sum()``)."""
    return pairwise_sum(a, np.empty((64, 2), np.int64), np.empty(64, a.dtype))


@njit
def range_spread(points, q_lo, q_hi):
    """``percentile_linear(r, q_hi) - percentile_linear(r, q_lo)`` of the ranges ``r`` of the
    (K >= 1, 3) points (:func:`row_norms`), the same values, in one compiled call."""
    r = np.empty(points.shape[0])
    for i in range(r.size):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        r[i] = np.sqrt(x * x + y * y + z * z)
    return _linear_percentile(r, q_hi) - _linear_percentile(r, q_lo)


@njit
def _linear_percentile(a, q):
    """:func:`percentile_linear` of a float64 array, compiled: the lower neighbour by
    selection, the upper one the smallest above it."""
    lo, hi, gamma = _linear_index(a.size, q)
    part = a.copy()
    below = select_kth(part, lo, 0, a.size - 1)
    above = part[lo + 1 :].min() if hi != lo else below
    return _linear_value(below, above, gamma)


@njit
def _linear_index(n, q):
    """(lo, hi, gamma): the neighbours and weight of numpy's linear percentile ``q`` of n."""
    virtual = (n - 1) * (q / 100)  # numpy's virtual index of the linear method
    if virtual >= n - 1:
        return n - 1, n - 1, virtual + 1  # numpy takes the last element twice
    if virtual < 0:
        return 0, 0, virtual
    lo = int(np.floor(virtual))
    return lo, lo + 1, virtual - lo


@njit
def _linear_value(below, above, gamma):
    """numpy's interpolation between the neighbours ``below``, ``above`` (its two forms)."""
    diff = above - below
    if gamma >= 0.5:
        return above - diff * (1 - gamma)
    return below + diff * gamma


@njit
def in_any_box(u, v, boxes):
    """The indices (increasing) of the pixels with ``x1 <= u < x2``, ``y1 <= v <= y2`` for
    at least one of the (B, 4) ``boxes`` (x1, y1, x2, y2)."""
    idx = np.empty(u.size, np.int64)
    m = 0
    for i in range(u.size):
        for b in range(boxes.shape[0]):
            if (
                u[i] >= boxes[b, 0]
                and u[i] < boxes[b, 2]
                and v[i] >= boxes[b, 1]
                and v[i] <= boxes[b, 3]
            ):
                idx[m] = i
                m += 1
                break
    return idx[:m].copy()


@njit
def box_candidates(by_u, u_by_u, v, box):
    """The indices of the pixels in ``box`` (x1 <= u < x2, y1 <= v <= y2) among ``by_u``
    (indices ordered by u, ties by index; ``u_by_u`` their u, increasing), in that order:
    the range of u by binary search, then the rows."""
    lo = np.searchsorted(u_by_u, box[0])
    hi = np.searchsorted(u_by_u, box[2])
    out = np.empty(max(hi - lo, 0), np.int64)
    m = 0
    for j in range(lo, hi):
        i = by_u[j]
        if v[i] >= box[1] and v[i] <= box[3]:
            out[m] = i
            m += 1
    return out[:m].copy()


@njit
def select_kth(a, k, lo, hi):
    """Rearrange ``a[lo:hi + 1]`` (k in it, no NaN) so that ``a[k]`` is its (k - lo)-th
    smallest, none larger before it, none smaller after it (Hoare's selection, median of
    three); returns ``a[k]``."""
    while hi > lo:
        mid = (lo + hi) // 2
        if a[mid] < a[lo]:
            a[mid], a[lo] = a[lo], a[mid]
        if a[hi] < a[lo]:
            a[hi], a[lo] = a[lo], a[hi]
        if a[hi] < a[mid]:
            a[hi], a[mid] = a[mid], a[hi]
        pivot = a[mid]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return a[k]
