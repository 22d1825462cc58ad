"""Segmentation of a spinning-LiDAR sweep: Euclidean and scan-line clustering, scan rings
from elevation angles, azimuth and elevation of points.

Pure functions on arrays; points are (N, 3) float64 metres in the sensor's frame (sensor at
the origin).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def euclidean_clusters(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, int]:
    """Connected components of the graph linking points closer than ``tolerance``.

    Args:
        points: (N, D) float64 coordinates (metres, or any scaled feature space).
        tolerance: link distance in the same units.

    Returns:
        ``(labels (N,) int64, n_clusters)``; labels are ordered by decreasing cluster size
        (label 0 = largest cluster).
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, np.int64), 0
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    return _components(n, pairs[:, 0], pairs[:, 1])


def scan_clusters(
    points: np.ndarray,
    azimuth_tolerance_rad: float,
    elevation_tolerance_rad: float,
    range_tolerance_m: float,
    rings: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Range-adaptive Euclidean clustering of a spinning-LiDAR sweep.

    Two points are linked when they are close in azimuth, elevation *and* range, i.e. the
    plain Euclidean clustering of the scaled coordinates ``(cos az / ta, sin az / ta,
    el / te, r / tr)`` with link distance 1. Unlike a fixed metric tolerance this keeps an
    object whose scan lines are far apart (2 deg between VLP-16 rings: 10 cm at 3 m, 17 cm
    at 5 m) in one cluster, while still separating it from a wall behind it. The azimuth
    enters through its unit circle, so there is no seam at +/- pi.

    Args:
        points: (N, 3) float64 metres, sensor at the origin.
        azimuth_tolerance_rad, elevation_tolerance_rad: angular link distances; the
            elevation one must exceed the ring spacing.
        range_tolerance_m: link distance in range (metres).
        rings: optional (N,) ring labels. With them, the faster scan-line graph is used
            instead: each point links to its two azimuth neighbours each way on its own ring
            and to the four nearest-azimuth points of the next ring up (rings ordered by mean
            elevation),
            when within the azimuth and range tolerances and the two rings' mean elevations
            differ by at most ``elevation_tolerance_rad``.

    Returns:
        ``(labels (N,) int64, n_clusters)``, label 0 = largest cluster.
    """
    if rings is not None and len(points):
        return _ring_graph_clusters(
            points, rings, azimuth_tolerance_rad, elevation_tolerance_rad, range_tolerance_m
        )
    az = azimuth_rad(points)
    feats = np.stack(
        [
            np.cos(az) / azimuth_tolerance_rad,
            np.sin(az) / azimuth_tolerance_rad,
            elevation_rad(points) / elevation_tolerance_rad,
            np.linalg.norm(points, axis=1) / range_tolerance_m,
        ],
        axis=1,
    )
    return euclidean_clusters(feats, 1.0)


def _components(n: int, pairs_i: np.ndarray, pairs_j: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected components of an undirected graph, labels ordered by decreasing size."""
    graph = coo_matrix((np.ones(len(pairs_i), np.int8), (pairs_i, pairs_j)), shape=(n, n))
    n_clusters, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels, minlength=n_clusters)
    order = np.argsort(-sizes, kind="stable")
    rank = np.empty(n_clusters, np.int64)
    rank[order] = np.arange(n_clusters)
    return rank[labels], int(n_clusters)


def _ring_graph_clusters(points, rings, tol_az, tol_el, tol_r) -> tuple[np.ndarray, int]:
    """Scan-line graph clustering (see :func:`scan_clusters` with ``rings``)."""
    n = len(points)
    az = azimuth_rad(points)
    rng_m = np.linalg.norm(points, axis=1)
    el = elevation_rad(points)
    ring_ids, ring_of = np.unique(np.asarray(rings), return_inverse=True)
    ring_of = ring_of.ravel()
    mean_el = np.bincount(ring_of, weights=el) / np.bincount(ring_of)
    level = np.empty(len(ring_ids), np.int64)  # rank of each ring by elevation
    level[np.argsort(mean_el, kind="stable")] = np.arange(len(ring_ids))
    lev = level[ring_of]
    order = np.lexsort((az, lev))
    lev_s, az_s, r_s = lev[order], az[order], rng_m[order]
    starts = np.searchsorted(lev_s, np.arange(len(ring_ids) + 1))
    pi, pj = [], []
    el_by_level = np.sort(mean_el)
    for k in range(len(ring_ids)):
        a0, a1 = starts[k], starts[k + 1]
        if a1 == a0:
            continue
        i = np.arange(a0, a1)
        # Two neighbours each way along the ring (including the seam at +/- pi) and four on
        # the next ring: a dual-return sensor puts two points at one azimuth.
        for step in (1, 2) if a1 - a0 >= 2 else ():
            pi.append(i)
            pj.append(a0 + np.mod(i - a0 + step, a1 - a0))
        if k + 1 < len(ring_ids) and el_by_level[k + 1] - el_by_level[k] <= tol_el:
            b0, b1 = starts[k + 1], starts[k + 2]
            if b1 > b0:
                pos = np.searchsorted(az_s[b0:b1], az_s[i])
                for off in (-2, -1, 0, 1):
                    pi.append(i)
                    pj.append(b0 + np.mod(pos + off, b1 - b0))
    if not pi:
        return _components(n, np.zeros(0, np.int64), np.zeros(0, np.int64))
    i, j = np.concatenate(pi), np.concatenate(pj)
    d_az = np.abs((az_s[i] - az_s[j] + np.pi) % (2 * np.pi) - np.pi)
    ok = (d_az <= tol_az) & (np.abs(r_s[i] - r_s[j]) <= tol_r)
    return _components(n, order[i[ok]], order[j[ok]])


def elevation_rad(points: np.ndarray) -> np.ndarray:
    """(N,) elevation angle of each point above the sensor's x-y plane (radians)."""
    return np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1]))


def azimuth_rad(points: np.ndarray) -> np.ndarray:
    """(N,) azimuth angle atan2(y, x) of each point (radians, in (-pi, pi])."""
    return np.arctan2(points[:, 1], points[:, 0])


def rings_from_elevation(points: np.ndarray, gap_deg: float) -> np.ndarray:
    """Scan-ring labels for a cloud without a ``ring`` field, by clustering elevation angles.

    Sorted elevation angles are split wherever two consecutive values differ by more than
    ``gap_deg``: points of one laser share (almost) one elevation, lasers are separated by
    their spacing (2 deg on a VLP-16, ~0.4 deg on an HDL-64). Best used on a small region
    (one object), where the elevation spread within a ring is small.

    Returns:
        (N,) int64 ring labels, 0 = lowest elevation.
    """
    if len(points) == 0:
        return np.zeros(0, np.int64)
    elev = elevation_rad(points)
    order = np.argsort(elev, kind="stable")
    breaks = np.diff(elev[order]) > np.radians(gap_deg)
    labels = np.empty(len(points), np.int64)
    labels[order] = np.concatenate([[0], np.cumsum(breaks)])
    return labels


def ring_labels(points: np.ndarray, ring_field: np.ndarray | None, gap_deg: float) -> np.ndarray:
    """(N,) int64 ring labels: the ``ring`` field when given, else
    :func:`rings_from_elevation` of the (N, 3) points with ``gap_deg``."""
    if ring_field is not None:
        return ring_field.astype(np.int64)
    return rings_from_elevation(points, gap_deg)
