"""The end points of the scan rings crossing a planar board: its left and right edges as
the LiDAR samples them, corrected for the azimuth step and the beam footprint."""

from __future__ import annotations

import numpy as np


def ring_edge_points(
    points_q: np.ndarray,
    azimuth: np.ndarray,
    rings: np.ndarray,
    compensation: float = 0.5,
    beam_divergence_rad: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Left and right end points of each ring's run of points on the board (2-D).

    Each ring crosses the board once; its first and last point (by azimuth) lie *inside* the
    true edge: the edge is somewhere between the last point on the board and the next
    sample, which missed it, i.e. uniformly within one azimuth step beyond the end point.
    Each end point is therefore moved outward, along the ring's direction in the plane, by
    ``compensation`` (0.5 = the mean offset) times the ring's mean in-plane point spacing;
    the remaining error is uniform in +/- half a step (std step / sqrt(12)). With a beam
    footprint (``beam_divergence_rad`` > 0) the last return lies up to half a footprint
    outside the edge instead; each end point is also moved inward by
    ``beam_divergence_rad / 2`` times the ring's in-plane length per radian of azimuth.

    Args:
        points_q: (K, 2) float64 in-plane coordinates (metres).
        azimuth: (K,) float64 azimuth (radians, unwrapped around the board).
        rings: (K,) int ring labels.
        compensation: fraction of the azimuth step to move each end point outward.
        beam_divergence_rad: full horizontal beam divergence (radians); 0 = thin rays.

    Returns:
        ``(edges_q (E, 2), edge_index (E,) index into points_q of each raw end point,
        ring_spacing_m)`` where ring_spacing_m is the median in-plane distance between
        consecutive rings (nan with fewer than 2 rings).
    """
    order = np.lexsort((azimuth, rings))
    r_sorted = rings[order]
    first = np.flatnonzero(np.r_[True, r_sorted[1:] != r_sorted[:-1]])
    last = np.r_[first[1:] - 1, len(order) - 1]
    count = last - first + 1
    keep = count >= 2
    first, last, count = first[keep], last[keep], count[keep]
    q_first, q_last = points_q[order[first]], points_q[order[last]]
    direction = q_last - q_first
    length = np.linalg.norm(direction, axis=1)
    ok = length > 1e-9
    first, last, count = first[ok], last[ok], count[ok]
    q_first, q_last, direction, length = q_first[ok], q_last[ok], direction[ok], length[ok]
    if len(first) == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64), float("nan")
    direction = direction / length[:, None]
    # Mean in-plane spacing of the ring's samples (run length / gaps): the azimuth step.
    shift_m = compensation * length / (count - 1)
    if beam_divergence_rad > 0:  # half the beam footprint, in-plane along the ring
        span_rad = np.abs(azimuth[order[last]] - azimuth[order[first]])
        shift_m = shift_m - 0.5 * beam_divergence_rad * length / np.maximum(span_rad, 1e-9)
    shift = shift_m[:, None] * direction
    edges = np.empty((2 * len(first), 2))
    edges[0::2] = q_first - shift
    edges[1::2] = q_last + shift
    index = np.empty(2 * len(first), np.int64)
    index[0::2], index[1::2] = order[first], order[last]
    spacing = float("nan")
    if len(first) >= 2:
        ref = direction[0]
        signs = np.where(direction @ ref >= 0, 1.0, -1.0)
        mean_dir = (direction * signs[:, None]).mean(axis=0)
        across = np.array([-mean_dir[1], mean_dir[0]]) / np.linalg.norm(mean_dir)
        centres = (q_first + q_last) / 2.0
        offsets = np.sort(centres @ across)
        spacing = float(np.median(np.diff(offsets)))
    return edges, index, spacing
