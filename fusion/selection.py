"""Which points of a box's frustum are its object: the cluster that best explains the box.

A box's candidates are the clusters of the points in its enlarged frustum. A cluster is
scored by how many of its points lie in the box and how few outside it (background
structures spill out of the box), by how well its depth fits the box's height for the class
(a log-normal cue), by its footprint (no larger than the class allows; a too large one is
split along the range) and by how much of the box it fills. Boxes are settled greedily,
best-explained first, and the points a box takes are no longer available to the others.
"""

from __future__ import annotations

import heapq
import math
from typing import NamedTuple

import numpy as np

from lidarcam.fusion.candidates import (
    cluster_groups,
    kth_smallest,
    range_pieces,
    range_split_labels,
)
from lidarcam.fusion.priors import class_prior, max_extent_m
from lidarcam.fusion.settings import FusionSettings
from lidarcam.jit import njit


class Selection(NamedTuple):
    """The points chosen for one box and how clear the choice was.

    Attributes:
        index: (K,) int64 indices into the reference-frame points P.
        depth_weight: the depth cue's weight of the chosen cluster (1: fits the box height).
        score: its score.
        log_depth_ratio: log of its depth / the depth the box height implies for the class.
        runner_up_score: score of the best candidate at another depth (0: none).
        runner_up_range_m: that candidate's nearest-surface range (NaN: none).
        note: a remark for the report (points shared with an overlapping box), or None.
    """

    index: np.ndarray
    depth_weight: float = 1.0
    score: float = 0.0
    log_depth_ratio: float = 0.0
    runner_up_score: float = 0.0
    runner_up_range_m: float = float("nan")
    note: str | None = None


EMPTY = Selection(np.zeros(0, np.int64))


class Frustum(NamedTuple):
    """The points of one box's enlarged frustum (:func:`box_frustum`), K of them.

    Attributes:
        idx: (K,) int64 their indices into P.
        in_box: (K,) bool those in the (shrunk) box itself.
        ranges: (K,) float64 their ranges from the reference frame's origin.
        labels: (K,) int64 their cluster labels.
        by_label: the positions of the points in the box ordered by label (then position).
        stats: (K, 4) x, z, u, v per point, what :func:`choose_cluster` takes per cluster
            (the frustum is scored again each time a nearer box takes points from it: what
            does not depend on the free points is computed once).
        extent: (4,) u_min, v_min, u_max, v_max of its pixels.
    """

    idx: np.ndarray
    in_box: np.ndarray
    ranges: np.ndarray
    labels: np.ndarray
    by_label: np.ndarray
    stats: np.ndarray
    extent: np.ndarray


def box_frustum(
    idx: np.ndarray,
    box: tuple[float, float, float, float],
    P: np.ndarray,
    uv: np.ndarray,
    labels: np.ndarray,
    settings: FusionSettings,
) -> Frustum | None:
    """The points of one box's enlarged frustum with their cluster labels.

    Args:
        idx: (K,) int64 indices into P of the points in the enlarged box.
        box: (x1, y1, x2, y2) pixels.
        P: (N, 3) float64 non-ground points, reference frame, metres.
        uv: (N, 2) float64 their pixels.
        labels: (N,) int64 cluster labels (-1 outside every frustum).
        settings: for ``shrink`` (the box shrunk by this fraction per side is "in the box").
    Returns:
        The :class:`Frustum` of the K points, or None when none of them lies in the box
        itself.
    """
    w, h = box[2] - box[0], box[3] - box[1]
    shrink = settings.shrink
    bounds = np.array(
        [box[0] + shrink * w, box[1] + shrink * h, box[2] - shrink * w, box[3] - shrink * h]
    )
    in_box, ranges, lab, stats, extent, by_label = _frustum_arrays(idx, P, uv, labels, bounds)
    if by_label.size == 0:  # no point in the box
        return None
    return Frustum(idx, in_box, ranges, lab, by_label, stats, extent)


@njit
def _frustum_arrays(idx, P, uv, labels, bounds):
    """The per-point arrays of :func:`box_frustum` in one pass: (in_box, ranges, labels,
    stats, extent, by_label); ``bounds`` (4,) the (shrunk) box's u_lo, v_lo, u_hi, v_hi
    (inclusive)."""
    k = idx.size
    in_box = np.empty(k, np.bool_)
    ranges = np.empty(k)
    lab = np.empty(k, np.int64)
    stats = np.empty((k, 4))
    extent = np.array([np.inf, np.inf, -np.inf, -np.inf])
    n_in = 0
    for j in range(k):
        i = idx[j]
        x, y, z = P[i, 0], P[i, 1], P[i, 2]
        u, v = uv[i, 0], uv[i, 1]
        ranges[j] = np.sqrt(x * x + y * y + z * z)
        lab[j] = labels[i]
        stats[j, 0], stats[j, 1], stats[j, 2], stats[j, 3] = x, z, u, v
        extent[0], extent[1] = min(extent[0], u), min(extent[1], v)
        extent[2], extent[3] = max(extent[2], u), max(extent[3], v)
        inside = u >= bounds[0] and u <= bounds[2] and v >= bounds[1] and v <= bounds[3]
        in_box[j] = inside
        n_in += inside
    by_label = np.empty(n_in, np.int64)
    if n_in == 0:
        return in_box, ranges, lab, stats, extent, by_label
    low, high = lab.min(), lab.max()
    # a counting sort of the positions in the box by label: stable, linear
    start = np.zeros(high - low + 2, np.int64)
    for j in range(k):
        if in_box[j]:
            start[lab[j] - low + 1] += 1
    for c in range(1, start.size):
        start[c] += start[c - 1]
    for j in range(k):
        if in_box[j]:
            c = lab[j] - low
            by_label[start[c]] = j
            start[c] += 1
    return in_box, ranges, lab, stats, extent, by_label


def assign_clusters(
    frusta: list[Frustum | None],
    parsed: list[tuple],
    fy: float,
    settings: FusionSettings,
    n_points: int,
) -> list[Selection]:
    """Greedy assignment of clusters to boxes, best-explained object first.

    ``frusta`` are the boxes' :func:`box_frustum`, ``parsed`` their ``(box_xyxy, label,
    score)``, ``fy`` the focal length (pixels) for the depth cue, ``n_points`` the size of P.
    Returns one selection per box, in order.

    Each round every unsettled box proposes its best cluster among the points still free;
    the proposal with the highest score is accepted and its points become owned, so a nearer
    object's points are not available to the box of a farther one behind it (and an occluded
    box cannot take the points of the object that occludes it).
    """
    owned = np.zeros(n_points, dtype=bool)
    empty = EMPTY
    proposals = [
        choose_cluster(fr, b, lab, fy, settings, owned)
        for fr, (b, lab, _) in zip(frusta, parsed, strict=True)
    ]
    unowned = list(proposals)  # each box's choice among all the points, for the check below
    result: list = [empty] * len(parsed)
    # The best open proposal from a heap (highest score, then lowest box number); an entry
    # is stale once its box's proposal changed. Only boxes whose frustum's pixel extent
    # touches the settled box's can lose points to it, so only those are checked.
    is_open = np.ones(len(parsed), dtype=bool)
    version = [0] * len(parsed)
    heap = [(-p[2], j, 0) for j, p in enumerate(proposals)]
    heapq.heapify(heap)
    extent = np.array([_uv_extent(fr) for fr in frusta], dtype=np.float64).reshape(
        -1, 4
    )  # u_min, v_min, u_max, v_max (NaN: no frustum)
    while heap:
        _, k, ver = heapq.heappop(heap)
        if not is_open[k] or ver != version[k]:
            continue
        result[k] = proposals[k]
        is_open[k] = False
        taken = proposals[k][0]
        if taken.size == 0:
            continue
        owned[taken] = True
        near = np.flatnonzero(
            is_open
            & (extent[:, 0] <= extent[k, 2])
            & (extent[:, 2] >= extent[k, 0])
            & (extent[:, 1] <= extent[k, 3])
            & (extent[:, 3] >= extent[k, 1])
        )
        for j in near:
            if owned[proposals[j][0]].any():
                fr = frusta[j]
                proposals[j] = choose_cluster(fr, parsed[j][0], parsed[j][1], fy, settings, owned)
                version[j] += 1
                heapq.heappush(heap, (-proposals[j][2], int(j), version[j]))
    # Two objects side by side at the same depth (people walking together) can hold one
    # cluster that the first box took whole: a box left with a depth its size rules out may
    # share the points of the overlapping box, flagged.
    for k in range(len(parsed)):
        if frusta[k] is None:
            continue
        strict_now = strict_depth_weight(result[k], settings)
        if strict_now >= 0.8:
            continue
        shared = unowned[k]  # = choose_cluster(frusta[k], ...) with no point owned
        strict_shared = strict_depth_weight(shared, settings)
        if strict_shared > 1.3 * strict_now and strict_shared >= 0.5:
            result[k] = shared._replace(note="shares points with an overlapping box")
    return result


def _uv_extent(frustum: Frustum | None) -> tuple[float, float, float, float]:
    """(u_min, v_min, u_max, v_max) pixels of a frustum's points; NaN when there is none."""
    if frustum is None:
        return (np.nan,) * 4
    return tuple(frustum.extent.tolist())


def strict_depth_weight(selection: Selection, settings: FusionSettings) -> float:
    """How well a selection's depth fits the box height for the class (both directions)."""
    if selection[0].size == 0:
        return 0.0
    return float(np.exp(-0.5 * (selection[3] / settings.depth_sigma) ** 2))


def range_split(ranges: np.ndarray, gap_m: float) -> np.ndarray:
    """Labels splitting 1-D ranges at gaps larger than ``gap_m`` (or 3 % of the range)."""
    return range_split_labels(np.ascontiguousarray(ranges, dtype=np.float64), float(gap_m))


def choose_cluster(
    frustum: Frustum | None,
    box: tuple[float, float, float, float],
    label: str,
    fy: float,
    settings: FusionSettings,
    owned: np.ndarray,
) -> Selection:
    """The points of the object in one box, among those not ``owned`` ((N,) bool over P).

    Returns:
        The :class:`Selection`: the chosen points, their depth cue and score, and the best
        candidate at another depth (ambiguity).
    """
    empty = EMPTY
    if frustum is None:
        return empty
    idx, _, ranges, labels, by_label, stats, _ = frustum
    prior = class_prior(label)
    box_h = box[3] - box[1]
    chosen, weight, score, log_ratio, ru_score, ru_range = _choose(
        idx,
        owned,
        by_label,
        labels,
        stats,
        ranges,
        float(box[2] - box[0]),
        float(box_h),
        float(fy * prior.height_m / max(box_h, 1.0)),
        float(max_extent_m(prior)),
        float(settings.depth_sigma),
        float(settings.near_quantile),
    )
    if chosen.size == 0:
        return empty
    return Selection(chosen, weight, score, log_ratio, ru_score, ru_range)


@njit
def _choose(
    idx, owned, by_label, labels, stats, ranges, box_w, box_h, z_expected, max_extent,
    depth_sigma, near_quantile,
):  # fmt: skip
    """:func:`choose_cluster` on a frustum's arrays: (the chosen points (indices into P; empty
    when no point of the box is free), depth weight, score, log depth ratio, runner-up score,
    runner-up near range).

    The candidates are the six largest groups of free points in the box by cluster, and the
    pieces along the range of those too large for the class (``max_extent``)."""
    free, members, starts, counts, total, lo, hi, z_mean = cluster_groups(
        idx, owned, by_label, labels, stats, 6
    )
    if members.size == 0:
        return members, 1.0, 0.0, 0.0, 0.0, np.nan
    n_top = starts.size
    # every candidate: positions in the frustum (concatenated), (n, total, z, extent, fill)
    cand_pos = [members[starts[t] : starts[t] + counts[t]] for t in range(n_top)]
    cand = np.empty((n_top, 5))
    for t in range(n_top):
        cand[t, 0], cand[t, 1], cand[t, 2] = counts[t], total[t], z_mean[t]
        cand[t, 3] = (hi[t, 0] - lo[t, 0]) + (hi[t, 1] - lo[t, 1])
        cand[t, 4] = min(max((hi[t, 2] - lo[t, 2]) / box_w, 0.05), 1.0) * min(
            max((hi[t, 3] - lo[t, 3]) / box_h, 0.05), 1.0
        )
    pieces = []
    for t in range(n_top):
        if cand[t, 3] > max_extent and cand[t, 0] > 1:
            # Too large for the class: several objects joined; split along the range.
            parts, offsets, part_stats = range_pieces(
                cand_pos[t], ranges, free, labels, stats, 0.5, box_w, box_h
            )
            for j in range(part_stats.shape[0]):
                cand_pos.append(parts[offsets[j] : offsets[j + 1]])
                pieces.append(part_stats[j])
    n_cand = len(cand_pos)
    scores = np.empty(n_cand)
    best, best_score, best_w, best_log = -1, -1.0, 1.0, 0.0
    for c in range(n_cand):
        row = cand[c] if c < n_top else pieces[c - n_top]
        n, tot, z_c, ext, f = row[0], row[1], row[2], row[3], row[4]
        # Box height underestimates the object when it is truncated/occluded: only penalise
        # depths nearer than expected (ratio < 1) and far beyond it, with a soft log-normal.
        log_ratio = math.log(z_c / z_expected)
        w_depth = math.exp(-0.5 * (log_ratio / depth_sigma) ** 2)
        if log_ratio > 0.0:
            w_depth = max(w_depth, math.exp(-0.5 * log_ratio**2))
        w_size = 1.0 if n < 2 or ext <= max_extent else 0.3
        # The object fills its box; a pole or a sign in front of it does not.
        score = n * (n / tot) * w_depth * w_size * (f if n > 1 else 0.0025) ** 0.5
        scores[c] = score
        if score > best_score:
            best, best_score, best_w, best_log = c, score, w_depth, log_ratio
    r = ranges[cand_pos[best]]
    near = kth_smallest(r, int(near_quantile * (r.size - 1)))
    gate = near + max_extent
    # The runner-up: the best candidate whose near surface is elsewhere along the ray.
    separation = max(1.0, 0.05 * near)
    ru_score, ru_range = 0.0, np.nan
    for c in range(n_cand):
        if scores[c] <= ru_score or c == best:
            continue
        rm = ranges[cand_pos[c]]
        near_m = kth_smallest(rm, int(near_quantile * (rm.size - 1)))
        if abs(near_m - near) > separation:
            ru_score, ru_range = scores[c], near_m
    chosen = cand_pos[best][r <= gate]
    return idx[chosen], best_w, best_score, best_log, ru_score, ru_range
