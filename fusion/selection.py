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

from lidarcam.fusion.arrays import row_norms, take_rows
from lidarcam.fusion.priors import class_prior, max_extent_m
from lidarcam.fusion.settings import FusionSettings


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
Frustum = tuple  # (idx, in_box, pts, ranges, labels, uv, by_label, stats): see box_frustum


def box_frustum(
    idx: np.ndarray,
    box: tuple[float, float, float, float],
    P: np.ndarray,
    uv: np.ndarray,
    labels: np.ndarray,
    inside,
    settings: FusionSettings,
) -> Frustum | None:
    """The points of one box's enlarged frustum with their cluster labels.

    Args:
        idx: (K,) int64 indices into P of the points in the enlarged box.
        box: (x1, y1, x2, y2) pixels.
        P: (N, 3) float64 non-ground points, reference frame, metres.
        uv: (N, 2) float64 their pixels.
        labels: (N,) int64 cluster labels (-1 outside every frustum).
        inside: ``inside(idx, box, shrink) -> (K,) bool``, the points in the (shrunk) box.
        settings: for ``shrink``.
    Returns:
        ``(idx, in_box, pts, ranges, labels, uv, by_label, stats)`` of the K points, or None
        when none of them lies in the box itself; ``by_label`` are the positions of the points
        in the box ordered by cluster label (then position), ``stats`` the (K, 4) x, z, u, v
        per point that :func:`choose_cluster` takes per cluster (the frustum is scored again
        each time a nearer box takes points from it: what does not depend on the free points
        is computed once, here).
    """
    in_box = inside(idx, box, settings.shrink)
    if not in_box.any():
        return None
    pts = take_rows(P, idx)
    lab = np.take(labels, idx)
    fuv = take_rows(uv, idx)
    in_pos = np.flatnonzero(in_box)
    by_label = in_pos[np.argsort(np.take(lab, in_pos), kind="stable")]
    stats = np.stack([pts[:, 0], pts[:, 2], fuv[:, 0], fuv[:, 1]], axis=1)
    return idx, in_box, pts, row_norms(pts), lab, fuv, by_label, stats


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
    uv = frustum[5]
    return (*uv.min(axis=0), *uv.max(axis=0))


def strict_depth_weight(selection: Selection, settings: FusionSettings) -> float:
    """How well a selection's depth fits the box height for the class (both directions)."""
    if selection[0].size == 0:
        return 0.0
    return float(np.exp(-0.5 * (selection[3] / settings.depth_sigma) ** 2))


def range_split(ranges: np.ndarray, gap_m: float) -> np.ndarray:
    """Labels splitting 1-D ranges at gaps larger than ``gap_m`` (or 3 % of the range)."""
    order = np.argsort(ranges)
    r = ranges[order]
    cuts = (r[1:] - r[:-1]) > np.maximum(gap_m, 0.03 * r[1:])
    in_order = np.zeros(r.size, dtype=np.int64)
    np.cumsum(cuts, out=in_order[1:])
    labels = np.empty(r.size, dtype=np.int64)
    labels[order] = in_order
    return labels


def _runs(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, lengths) of the runs of equal values in a non-empty 1-D array."""
    change = np.empty(values.size, dtype=bool)
    change[0] = True
    np.not_equal(values[1:], values[:-1], out=change[1:])
    starts = np.flatnonzero(change)
    lengths = np.empty_like(starts)
    lengths[:-1] = starts[1:] - starts[:-1]
    lengths[-1] = values.size - starts[-1]
    return starts, lengths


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
    idx, in_box, pts, ranges, labels, uv_box, by_label, stats = frustum
    free = ~owned[idx]
    # The free points in the box grouped by cluster (the frustum's order by label, filtered),
    # then per-cluster statistics by reduceat.
    members_all = by_label[np.take(free, by_label)]  # positions in the frustum
    if members_all.size == 0:
        return empty
    n_all = np.bincount(labels[free])
    sorted_lab = np.take(labels, members_all)
    starts, counts = _runs(sorted_lab)
    top = np.argsort(-counts, kind="stable")[:6]
    g = take_rows(stats, members_all)
    lo = np.minimum.reduceat(g, starts, axis=0)[top]
    hi = np.maximum.reduceat(g, starts, axis=0)[top]
    z_mean = (np.add.reduceat(g[:, 1], starts) / counts)[top]
    extent = (hi[:, 0] - lo[:, 0]) + (hi[:, 1] - lo[:, 1])
    prior = class_prior(label)
    box_w, box_h = box[2] - box[0], box[3] - box[1]
    z_expected = float(fy * prior.height_m / max(box_h, 1.0))
    max_extent = max_extent_m(prior)
    n_c = counts[top].astype(np.float64)
    total = n_all[sorted_lab[starts[top]]].astype(np.float64)
    # np.clip as minimum(maximum()): the same values, without clip's overhead on 6 numbers
    fill = np.minimum(np.maximum((hi[:, 2] - lo[:, 2]) / box_w, 0.05), 1.0) * np.minimum(
        np.maximum((hi[:, 3] - lo[:, 3]) / box_h, 0.05), 1.0
    )
    # Python floats from here: scalar arithmetic on numpy scalars costs several times more
    # (the same IEEE operations, so the same values).
    bounds = [(int(starts[t]), int(starts[t] + counts[t])) for t in top.tolist()]
    candidates = [
        (members_all[a:b], n, tot, z, ext, f)
        for (a, b), n, tot, z, ext, f in zip(
            bounds,
            n_c.tolist(),
            total.tolist(),
            z_mean.tolist(),
            extent.tolist(),
            fill.tolist(),
            strict=True,
        )
    ]
    for i in [i for i, c in enumerate(candidates) if c[4] > max_extent and c[1] > 1]:
        # Too large for the class: several objects joined; split along the range.
        members = candidates[i][0]
        sub = range_split(ranges[members], 0.5)
        if sub.max() == 0:
            continue  # one piece along the range: nothing to split
        # The cluster's points in the whole frustum, to count what spills out of the box.
        spill = ranges[np.flatnonzero(free & (labels == labels[members[0]]))]
        for s_label in range(int(sub.max()) + 1):
            part = members[sub == s_label]
            if part.size >= 3:
                r_part = ranges[part]
                n_frustum = np.count_nonzero((spill >= r_part.min()) & (spill <= r_part.max()))
                pp, pu = take_rows(pts, part), take_rows(uv_box, part)
                f = min(max(np.ptp(pu[:, 0]) / box_w, 0.05), 1.0) * min(
                    max(np.ptp(pu[:, 1]) / box_h, 0.05), 1.0
                )
                candidates.append(
                    (
                        part,
                        float(part.size),
                        float(max(n_frustum, part.size)),
                        float(pp[:, 2].mean()),
                        ground_extent(pp),
                        f,
                    )
                )
    best, best_score, best_w, best_log = None, -1.0, 1.0, 0.0
    scored = []
    for members, n, tot, z_c, ext, f in candidates:
        # Box height underestimates the object when it is truncated/occluded: only penalise
        # depths nearer than expected (ratio < 1) and far beyond it, with a soft log-normal.
        log_ratio = math.log(z_c / z_expected)
        w_depth = math.exp(-0.5 * (log_ratio / settings.depth_sigma) ** 2)
        if log_ratio > 0.0:
            w_depth = max(w_depth, math.exp(-0.5 * log_ratio**2))
        w_size = 1.0 if n < 2 or ext <= max_extent else 0.3
        # The object fills its box; a pole or a sign in front of it does not.
        score = n * (n / tot) * w_depth * w_size * (f if n > 1 else 0.0025) ** 0.5
        scored.append((score, members))
        if score > best_score:
            best, best_score, best_w, best_log = members, score, w_depth, log_ratio
    r = ranges[best]
    k = int(settings.near_quantile * (r.size - 1))
    near = float(np.partition(r, k)[k])
    gate = near + max_extent
    # The runner-up: the best candidate whose near surface is elsewhere along the ray.
    separation = max(1.0, 0.05 * near)
    ru_score, ru_range = 0.0, float("nan")
    for score, members in scored:
        if score <= ru_score or members is best:
            continue
        rm = ranges[members]
        km = int(settings.near_quantile * (rm.size - 1))
        near_m = float(np.partition(rm, km)[km])
        if abs(near_m - near) > separation:
            ru_score, ru_range = float(score), near_m
    return Selection(idx[best[r <= gate]], best_w, float(best_score), best_log, ru_score, ru_range)


def ground_extent(points: np.ndarray) -> float:
    """Ground-plane extent proxy of (N, 3) reference-frame points: x span + z span."""
    x, z = points[:, 0], points[:, 2]
    return float(x.max() - x.min() + z.max() - z.min())
