"""Euclidean clustering on a voxel grid: connected components of occupied voxels.

Compiled (:func:`lidarcam.jit.njit`): the points' cells are keyed in x, y, z order, the
occupied ones (voxels) numbered in key order through a bitmap of their bounding grid (or a
radix sort of the keys when that grid is sparse), the runs of voxels along z joined with
the voxels of the four neighbouring columns by merge walks along the keys, union-find
giving the components: ~40 us per thousand points of a KITTI frame's frusta (the numpy
version: ~120). Two points join when their voxels touch (26-neighbourhood), i.e. points
closer than one voxel always join and points farther than two voxel diagonals never do.
"""

from __future__ import annotations

import numpy as np

from lidarcam.errors import DataError
from lidarcam.jit import njit

# Voxels numbered through a bitmap of the cells' bounding grid when it has at most this many
# cells a point (the grid's words are then fewer than the points), else by sorting the keys.
DENSE_CELLS_PER_POINT = 64
_MAX_CELL = 2.0**61  # cell indices within +-2**61 and grids under 2**62 cells: no int64 overflow


def voxel_clusters(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Label (N, 3) points by connected voxel clusters.

    The cell of a point is ``floor(p / voxel_m)`` per coordinate, computed in numpy's
    result dtype of the points and ``voxel_m`` (float32 points stay float32; other dtypes
    than float32/float64 are taken as float64).

    Returns:
        (N,) int64 cluster labels 0..C-1, numbered in the order of each cluster's first
        voxel (voxels ordered by x, then y, then z index).
    Raises:
        DataError: a coordinate is not finite, or the cells span more than ~2**61 voxels.
    """
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    dtype = np.result_type(points.dtype, voxel_m)
    if dtype not in (np.float32, np.float64):
        dtype = np.dtype(np.float64)
    labels = _voxel_pass(
        points.astype(dtype, copy=False), dtype.type(voxel_m), DENSE_CELLS_PER_POINT
    )
    return _checked(labels, points)


def _checked(labels: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The kernels' labels, or the DataError they signalled (by an empty result)."""
    if labels.size != points.shape[0]:
        raise DataError(
            f"clustering: points of shape {points.shape} have non-finite coordinates or span "
            "more cells than int64 keys hold"
        )
    return labels


def range_adaptive_clusters(
    points: np.ndarray,
    voxel_m: float,
    reference_m: float = 10.0,
    min_m: float = 0.2,
    max_m: float = 0.8,
) -> np.ndarray:
    """Cluster (N, 3) sensor-frame points (z forward, metres; computed in float64) with a
    voxel that grows with range as the beam spacing does:
    ``v(r) = clip(voxel_m * r / reference_m, min_m, max_m)``.

    The points are warped to (azimuth, elevation, range) coordinates in which one unit is
    ``v(r)`` metres at range r, across and along the line of sight, and clustered once with
    unit voxels.

    Returns:
        (N,) int64 labels, numbered as by :func:`voxel_clusters`.
    Raises:
        DataError: as :func:`voxel_clusters`.
    """
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    r1, r2 = reference_m * min_m / voxel_m, reference_m * max_m / voxel_m
    k = reference_m / voxel_m
    # The arctangents and the logarithm by numpy (its SIMD versions round differently from
    # the C library's that numba calls, and a last-bit change can move a point across a
    # cell boundary); the rest compiled, before and after.
    w = _warp_inputs(points.astype(np.float64, copy=False), r1)
    azimuth, elevation, log_r = np.arctan2(w[0], w[1]), np.arctan2(w[2], w[3]), np.log(w[4])
    # rho = integral of dr / v(r): linear below r1 and above r2, logarithmic between.
    rho1 = r1 / min_m
    rho2 = r1 / min_m + k * np.log(r2 / r1)
    constants = np.array([voxel_m, reference_m, min_m, max_m, r1, r2, k, rho1, rho2])
    labels = _warped_pass(azimuth, elevation, log_r, w[5], constants, DENSE_CELLS_PER_POINT)
    return _checked(labels, points)


@njit
def _warp_inputs(points, r1):
    """(6, N) float64 rows of (N, >=3) points: x, z, y, horizontal range ``sqrt(x^2 + z^2)``,
    ``max(r, r1) / r1``, range r (at least 1 mm): the inputs of numpy's arctan2 and log in
    :func:`range_adaptive_clusters` (contiguous: numpy's SIMD arctan2 is 2x slower on
    strided columns). ``a = b if a < b else a`` is ``np.maximum``, NaN included."""
    n = points.shape[0]
    out = np.empty((6, n), np.float64)
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        horizontal = np.sqrt(x * x + z * z)
        r = np.sqrt(horizontal * horizontal + y * y)
        r = 1e-3 if r < 1e-3 else r
        out[0, i], out[1, i], out[2, i], out[3, i] = x, z, y, horizontal
        out[4, i] = (r1 if r < r1 else r) / r1
        out[5, i] = r
    return out


@njit
def _warped_pass(azimuth, elevation, log_r, r, c, dense_per_point):
    """:func:`_label_cells` of the cells of the warped points (see
    :func:`range_adaptive_clusters`; ``c`` its constants), empty if a cell is out of range
    (:func:`_in_range`). All three branches of rho are computed and one selected, as by
    ``np.where``."""
    voxel_m, reference_m, min_m, max_m, r1, r2, k, rho1, rho2 = c
    n = r.size
    cells = np.empty((3, n), np.int64)
    ok = True
    for i in range(n):
        ri = r[i]
        v = voxel_m * ri / reference_m
        v = min_m if v < min_m else v  # np.minimum(np.maximum(v, min_m), max_m)
        v = max_m if v > max_m else v
        near, mid, far = ri / min_m, rho1 + k * log_r[i], rho2 + (ri - r2) / max_m
        rho = near if ri < r1 else (mid if ri < r2 else far)
        scale = ri / v
        cx, cy, cz = np.floor(azimuth[i] * scale), np.floor(elevation[i] * scale), np.floor(rho)
        ok &= _in_range(cx) & _in_range(cy) & _in_range(cz)
        cells[0, i], cells[1, i], cells[2, i] = np.int64(cx), np.int64(cy), np.int64(cz)
    if not ok:
        return np.zeros(0, np.int64)
    return _label_cells(cells, dense_per_point)


@njit
def _voxel_pass(points, voxel, dense_per_point):
    """:func:`_label_cells` of the cells ``floor(p / voxel)`` of (N, >=3) points, empty if
    a cell is out of range (:func:`_in_range`)."""
    n = points.shape[0]
    cells = np.empty((3, n), np.int64)
    ok = True
    for i in range(n):
        for j in range(3):
            cell = np.floor(points[i, j] / voxel)
            ok &= _in_range(cell)
            cells[j, i] = np.int64(cell)
    if not ok:
        return np.zeros(0, np.int64)
    return _label_cells(cells, dense_per_point)


@njit
def _in_range(cell):
    """Whether a cell index (a float) is within +-``_MAX_CELL`` (so not NaN, not inf)."""
    return cell > -_MAX_CELL and cell < _MAX_CELL


@njit
def _label_cells(cells, dense_per_point):
    """(N,) int64 labels of the connected components of the occupied cells of (3, N) int64
    cell indices (26-neighbourhood), numbered in the order of each component's smallest cell
    (x, then y, then z index).

    Cells are keyed ``(x * span_y + y) * span_z + z`` on the occupied cells' bounding grid
    grown by one free cell on each side (so a neighbour's key never wraps to another
    column), which orders keys as the cells. The voxels (distinct keys) are numbered in key
    order, by a bitmap of the grid when it has at most ``dense_per_point`` cells a point,
    else by a radix sort of the keys; :func:`_join_neighbours` joins them, and each
    component's root is its smallest voxel. Empty if the grid has 2**62 cells or more
    (its keys would overflow)."""
    n = cells.shape[1]
    lo_x, hi_x = cells[0, 0], cells[0, 0]
    lo_y, hi_y = cells[1, 0], cells[1, 0]
    lo_z, hi_z = cells[2, 0], cells[2, 0]
    for i in range(n):
        lo_x, hi_x = min(lo_x, cells[0, i]), max(hi_x, cells[0, i])
        lo_y, hi_y = min(lo_y, cells[1, i]), max(hi_y, cells[1, i])
        lo_z, hi_z = min(lo_z, cells[2, i]), max(hi_z, cells[2, i])
    span_x, span_y, span_z = hi_x - lo_x + 3, hi_y - lo_y + 3, hi_z - lo_z + 3
    cells_in_grid = float(span_x) * float(span_y) * float(span_z)
    if not cells_in_grid < 2.0 * _MAX_CELL:
        return np.zeros(0, np.int64)
    keys = np.empty(n, np.int64)
    for i in range(n):
        keys[i] = ((cells[0, i] - lo_x + 1) * span_y + (cells[1, i] - lo_y + 1)) * span_z + (
            cells[2, i] - lo_z + 1
        )
    if cells_in_grid <= dense_per_point * max(n, 64):
        voxel_keys, point_voxel = _voxels_by_bitmap(keys, span_x * span_y * span_z)
    else:
        voxel_keys, point_voxel = _voxels_by_sorting(keys)
    parent = _join_neighbours(voxel_keys, span_y, span_z)
    m = voxel_keys.size
    number = np.empty(m, np.int64)  # components numbered by their root, the smallest voxel
    c = 0
    for a in range(m):
        root = _root(parent, a)
        if root == a:
            number[a] = c
            c += 1
        else:
            number[a] = number[root]
    labels = np.empty(n, np.int64)
    for i in range(n):
        labels[i] = number[point_voxel[i]]
    return labels


@njit
def _popcount(x):
    """The number of set bits of a uint64 (LLVM makes this one instruction)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return np.int64((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@njit
def _voxels_by_bitmap(keys, size):
    """(the voxels' keys ascending (V,), each point's voxel number (N,)) of (N,) keys in
    [0, size), by a bitmap of the ``size`` cells: a voxel's number is its bit's rank."""
    words = (size + 63) >> 6
    bitmap = np.zeros(words, np.uint64)
    one = np.uint64(1)
    for key in keys:
        bitmap[key >> 6] |= one << np.uint64(key & 63)
    before = np.empty(words, np.int64)  # set bits in the words before
    m = 0
    for w in range(words):
        before[w] = m
        m += _popcount(bitmap[w])
    voxel_keys = np.empty(m, np.int64)
    for w in range(words):
        bits = bitmap[w]
        j = before[w]
        while bits != 0:
            low = bits & (np.uint64(0) - bits)
            voxel_keys[j] = (w << 6) + _popcount(low - one)
            bits ^= low
            j += 1
    point_voxel = np.empty(keys.size, np.int64)
    for i in range(keys.size):
        key = keys[i]
        below = bitmap[key >> 6] & ((one << np.uint64(key & 63)) - one)
        point_voxel[i] = before[key >> 6] + _popcount(below)
    return voxel_keys, point_voxel


@njit
def _voxels_by_sorting(keys):
    """:func:`_voxels_by_bitmap` of keys in [0, 2**63), by their radix sort."""
    n = keys.size
    order, sorted_keys = _sort_keys(keys)
    voxel_keys = np.empty(n, np.int64)
    point_voxel = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if i == 0 or sorted_keys[i] != sorted_keys[i - 1]:
            voxel_keys[m] = sorted_keys[i]
            m += 1
        point_voxel[order[i]] = m - 1
    return voxel_keys[:m].copy(), point_voxel


_MAX_DIGIT_BITS = 11  # radix sort: at most 2048 buckets a pass


@njit
def _sort_keys(keys):
    """(order, sorted keys) of (N,) int64 keys in [0, 2**63): a stable LSD radix sort, as
    few passes of at most ``_MAX_DIGIT_BITS`` bits as the largest key needs."""
    n = keys.size
    order = np.arange(n)
    values = keys.copy()
    largest = values.max()
    bits = 0
    while bits < 63 and (largest >> bits) > 0:
        bits += 1
    if bits == 0:
        return order, values
    passes = (bits + _MAX_DIGIT_BITS - 1) // _MAX_DIGIT_BITS
    digit_bits = (bits + passes - 1) // passes
    radix = 1 << digit_bits
    digit_mask = radix - 1
    order_tmp = np.empty(n, np.int64)
    values_tmp = np.empty(n, np.int64)
    count = np.empty(radix + 1, np.int64)
    for p in range(passes):
        shift = p * digit_bits
        count[:] = 0
        for i in range(n):
            count[((values[i] >> shift) & digit_mask) + 1] += 1
        for d in range(radix):
            count[d + 1] += count[d]
        for i in range(n):
            d = (values[i] >> shift) & digit_mask
            j = count[d]
            count[d] = j + 1
            order_tmp[j] = order[i]
            values_tmp[j] = values[i]
        order, order_tmp = order_tmp, order
        values, values_tmp = values_tmp, values
    return order, values


@njit
def _root(parent, v):
    """The root of voxel ``v``, halving the path on the way."""
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v


@njit
def _join_neighbours(voxel_keys, span_y, span_z):
    """Union-find parents of the voxels of ascending ``voxel_keys``, each joined to its
    occupied half-neighbours (those of larger key): z + 1 in its own column, z - 1..z + 1 in
    the columns (x, y + 1) and (x + 1, y - 1..y + 1). Per run of consecutive keys (voxels
    z0..z1 of one column: one star on its first voxel), the voxels z0 - 1..z1 + 1 of each
    neighbouring column, found by one merge walk per column along the keys. A root always
    goes under the smaller of the two, so each root is its set's smallest voxel."""
    m = voxel_keys.size
    parent = np.arange(m)
    starts = np.empty(m + 1, np.int64)
    runs = 0
    for a in range(m):
        if a > 0 and voxel_keys[a] == voxel_keys[a - 1] + 1:
            parent[a] = starts[runs - 1]
        else:
            starts[runs] = a
            runs += 1
    starts[runs] = m
    offsets = np.empty(4, np.int64)  # columns (0, +1), (+1, -1), (+1, 0), (+1, +1)
    for column in range(4):
        dx, dy = (0, 1) if column == 0 else (1, column - 2)
        offsets[column] = (dx * span_y + dy) * span_z
    position = np.zeros(4, np.int64)  # per column: the first voxel not below its window
    for run in range(runs):
        s, e = starts[run], starts[run + 1]
        ra = _root(parent, s)
        below, above = voxel_keys[s] - 1, voxel_keys[e - 1] + 1
        for column in range(4):
            offset = offsets[column]
            b = position[column]
            while b < m and voxel_keys[b] < below + offset:
                b += 1
            position[column] = b
            while b < m and voxel_keys[b] <= above + offset:
                rb = _root(parent, b)
                lo, hi = min(ra, rb), max(ra, rb)
                parent[hi] = lo
                ra = lo
                b += 1
    return parent
