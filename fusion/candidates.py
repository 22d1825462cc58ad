"""The candidate objects of one box's frustum, compiled: the free points in the box grouped
by cluster with the largest groups' statistics, and the pieces along the range of a cluster
too large for its class (:mod:`lidarcam.fusion.selection` scores them and chooses).

Each is one pass (or a few) over the frustum's points, called each time a box's choice is
made again after a nearer box took points from it.
"""

from __future__ import annotations

import numpy as np

from lidarcam.fusion.arrays import select_kth
from lidarcam.jit import njit


@njit
def range_split_labels(ranges, gap_m):
    """:func:`range_split`'s labels without a sort (numba's sorts are ~10x slower than
    numpy's): the values in buckets of ``BUCKET_SHARE * gap_m`` (two values in one bucket are
    nearer than any cut), so the neighbours in sorted order that may be cut are the last of
    one occupied bucket and the first of the next. Sorts when the buckets would
    outnumber the values by far."""
    n = ranges.size
    labels = np.zeros(n, np.int64)
    if n == 0:
        return labels
    lo, hi = ranges.min(), ranges.max()
    width = BUCKET_SHARE * gap_m
    n_buckets = int((hi - lo) / width) + 1
    if n_buckets > 4 * n + 64 or not width > 0:
        order = np.argsort(ranges)
        current = 0
        for j in range(1, n):
            r, previous = ranges[order[j]], ranges[order[j - 1]]
            if r - previous > max(gap_m, 0.03 * r):
                current += 1
            labels[order[j]] = current
        return labels
    b_lo = np.full(n_buckets, np.inf)
    b_hi = np.full(n_buckets, -np.inf)
    bucket = np.empty(n, np.int64)
    for j in range(n):
        k = min(int((ranges[j] - lo) / width), n_buckets - 1)
        bucket[j] = k
        b_lo[k] = min(b_lo[k], ranges[j])
        b_hi[k] = max(b_hi[k], ranges[j])
    b_label = np.zeros(n_buckets, np.int64)
    current, previous = 0, np.nan
    for k in range(n_buckets):
        if b_lo[k] > b_hi[k]:
            continue  # empty
        r = b_lo[k]
        if previous == previous and r - previous > max(gap_m, 0.03 * r):
            current += 1
        b_label[k] = current
        previous = b_hi[k]
    for j in range(n):
        labels[j] = b_label[bucket[j]]
    return labels


BUCKET_SHARE = 0.9  # range_split's buckets: 0.9 of the gap (a margin over rounding)


@njit
def range_pieces(members, ranges, free, labels, stats, gap_m, box_w, box_h):
    """The pieces of one too-large cluster split along the range (:func:`range_split`),
    those of at least 3 points, as candidates: (positions (M,) of all pieces, offsets (P+1,)
    into them, (P, 5) per piece: points, points of its cluster within its range span in the
    whole frustum (at least its own), mean z, ground extent (x span + z span), box fill).
    ``members`` are positions in the frustum, ``stats`` its (K, 4) x, z, u, v; nothing
    when the cluster is one piece along the range."""
    sub = range_split_labels(ranges[members], gap_m)
    n_sub = sub.max() + 1 if sub.size else 0
    parts = np.empty(members.size, np.int64)
    offsets = np.zeros(n_sub + 1, np.int64)
    out = np.empty((n_sub, 5))
    if n_sub <= 1:
        return parts[:0], offsets[:1], out[:0]
    label = labels[members[0]]
    m, n_parts = 0, 0
    for s_label in range(n_sub):
        start = m
        r_lo, r_hi = np.inf, -np.inf
        z_sum = 0.0
        lo = np.full(4, np.inf)
        hi = np.full(4, -np.inf)
        for j in range(members.size):
            if sub[j] == s_label:
                p = members[j]
                parts[m] = p
                m += 1
                r_lo, r_hi = min(r_lo, ranges[p]), max(r_hi, ranges[p])
                z_sum += stats[p, 1]
                for c in range(4):
                    lo[c], hi[c] = min(lo[c], stats[p, c]), max(hi[c], stats[p, c])
        size = m - start
        if size < 3:
            m = start
            continue
        n_frustum = 0
        for q in range(ranges.size):
            if free[q] and labels[q] == label and ranges[q] >= r_lo and ranges[q] <= r_hi:
                n_frustum += 1
        fill = min(max((hi[2] - lo[2]) / box_w, 0.05), 1.0) * min(
            max((hi[3] - lo[3]) / box_h, 0.05), 1.0
        )
        out[n_parts, 0] = size
        out[n_parts, 1] = max(n_frustum, size)
        out[n_parts, 2] = z_sum / size
        out[n_parts, 3] = hi[0] - lo[0] + hi[1] - lo[1]
        out[n_parts, 4] = fill
        n_parts += 1
        offsets[n_parts] = m
    return parts[:m], offsets[: n_parts + 1], out[:n_parts]


@njit
def kth_smallest(values, k):
    """The k-th smallest of ``values`` (0-based): ``np.partition(values, k)[k]``."""
    return select_kth(values.copy(), k, 0, values.size - 1)


@njit
def cluster_groups(idx, owned, by_label, labels, stats, n_top):
    """The free points of a frustum in its box, grouped by cluster label, and the
    ``n_top`` largest groups (ties: lower label first) with their statistics.

    ``idx`` (K,) the frustum's points (into ``owned``, (N,) bool), ``by_label`` the positions
    of its points in the box ordered by label, ``labels`` (K,), ``stats`` (K, 4) x, z, u, v.
    Returns (free (K,) bool, members (M,) positions of the free points in the box ordered by
    label, then per top group: start in members, count, the count of the group's label
    among all free points of the frustum, min (T, 4) and max (T, 4) of stats, mean z)."""
    k = idx.size
    free = np.empty(k, np.bool_)
    top_label = -1
    for j in range(k):
        free[j] = not owned[idx[j]]
        if labels[j] > top_label:
            top_label = labels[j]
    n_label = np.zeros(top_label + 1, np.int64)
    for j in range(k):
        if free[j]:
            n_label[labels[j]] += 1
    members = np.empty(by_label.size, np.int64)
    m = 0
    for p in by_label:
        if free[p]:
            members[m] = p
            m += 1
    members = members[:m]
    # runs of equal labels
    run_start = np.empty(m, np.int64)
    run_count = np.empty(m, np.int64)
    n_runs = 0
    for j in range(m):
        if j == 0 or labels[members[j]] != labels[members[j - 1]]:
            run_start[n_runs] = j
            run_count[n_runs] = 0
            n_runs += 1
        run_count[n_runs - 1] += 1
    # the largest runs, in decreasing count (a stable order: the earlier run first on ties)
    n_out = min(n_top, n_runs)
    taken = np.zeros(n_runs, np.bool_)
    order = np.empty(n_out, np.int64)
    for t in range(n_out):
        best = -1
        for r in range(n_runs):
            if not taken[r] and (best < 0 or run_count[r] > run_count[best]):
                best = r
        taken[best] = True
        order[t] = best
    starts = np.empty(n_out, np.int64)
    counts = np.empty(n_out, np.int64)
    total = np.empty(n_out, np.float64)
    lo = np.empty((n_out, 4))
    hi = np.empty((n_out, 4))
    z_mean = np.empty(n_out)
    for t in range(n_out):
        r = order[t]
        a, n = run_start[r], run_count[r]
        starts[t], counts[t] = a, n
        total[t] = n_label[labels[members[a]]]
        z_sum = 0.0
        for c in range(4):
            lo[t, c] = stats[members[a], c]
            hi[t, c] = stats[members[a], c]
        for j in range(a, a + n):
            p = members[j]
            for c in range(4):
                lo[t, c] = min(lo[t, c], stats[p, c])
                hi[t, c] = max(hi[t, c], stats[p, c])
            z_sum += stats[p, 1]
        z_mean[t] = z_sum / n
    return free, members, starts, counts, total, lo, hi, z_mean
