"""Planes in point clouds: least squares, RANSAC (optionally tilt-limited: the ground), and
in-plane axes. The one plane fitter of the package, used by the board detection and by the
fusion's ground rejection.

Convention: a plane is a unit normal ``n`` (3,) float64 and an offset ``d`` (metres) such
that the points ``p`` on it satisfy ``n . p = d``; ``n . p - d`` is the signed distance of
``p`` (positive on the side the normal points to). Points are (N, 3) float64 metres in one
frame. Pure functions on arrays.
"""

from __future__ import annotations

import numpy as np

from lidarcam.errors import ConfigError
from lidarcam.geometry import dot3
from lidarcam.jit import njit

TILT_FALLBACKS = ("keep", "through_inliers")


def fit_plane_lsq(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through (N >= 3, 3) points: unit normal n (3,) and d with n . p = d.

    The normal is the smallest singular vector of the centred points (total least squares);
    its sign is arbitrary (see :func:`orient_normal`).
    """
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = vt[2]
    return normal, float(normal @ centroid)


def orient_normal(normal: np.ndarray, d: float, towards: np.ndarray) -> tuple[np.ndarray, float]:
    """Flip (n, d) so that the point ``towards`` (3,) lies on the positive side (n . p > d)."""
    if normal @ towards - d < 0:
        return -normal, -d
    return normal, d


def plane_basis(normal: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """(2, 3) orthonormal in-plane axes (e1, e2) with e1 x e2 = normal.

    e2 is ``up`` projected into the plane (the "vertical" of the plane), e1 is horizontal.
    Falls back to the x axis when the plane is perpendicular to ``up``.
    """
    e2 = up - (up @ normal) * normal
    if np.linalg.norm(e2) < 1e-6:
        alt = np.array([1.0, 0.0, 0.0])
        e2 = alt - (alt @ normal) * normal
    e2 = e2 / np.linalg.norm(e2)
    e1 = np.cross(e2, normal)
    return np.stack([e1, e2])


def _hypotheses(
    points: np.ndarray,
    rng: np.random.Generator,
    n_iterations: int,
    axis: np.ndarray | None,
    max_tilt_deg: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Planes through random point triples: unit normals (K, 3) and offsets d (K,), after
    dropping degenerate triples and (with ``axis``) normals tilted beyond ``max_tilt_deg``."""
    sample = rng.integers(0, len(points), size=(n_iterations, 3))
    p0, p1, p2 = points[sample[:, 0]], points[sample[:, 1]], points[sample[:, 2]]
    a, b = p1 - p0, p2 - p0
    # a x b by its components: the values of np.cross, at a third of its overhead
    normals = np.empty_like(a)
    normals[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    normals[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    normals[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    normals = normals[ok] / norms[ok, None]
    p0 = p0[ok]
    if axis is not None and max_tilt_deg < 90.0:
        cos_tilt = np.abs(normals @ np.asarray(axis, dtype=np.float64))
        keep = cos_tilt >= np.cos(np.radians(max_tilt_deg))
        normals, p0 = normals[keep], p0[keep]
    return normals, (normals * p0).sum(axis=1)


def fit_plane_ransac(
    points: np.ndarray,
    threshold_m: float,
    rng: np.random.Generator,
    n_iterations: int = 200,
    max_eval_points: int | None = 3000,
    axis: np.ndarray | None = None,
    max_tilt_deg: float = 90.0,
    refine_iterations: int = 2,
    min_hypothesis_inliers: float = 0.0,
    tilt_fallback: str = "keep",
) -> tuple[np.ndarray, float, np.ndarray] | None:
    """RANSAC plane, vectorised: all hypotheses are scored at once (no BLAS on the points).

    Random draws, in this order: ``n_iterations`` point triples, then (only when there are
    more than ``max_eval_points`` points) the ``max_eval_points`` indices of the points the
    hypotheses are scored on.

    Args:
        points: (N, 3) float64 metres.
        threshold_m: inlier distance to the plane (metres).
        rng: seeded generator (the result is deterministic for a given seed).
        n_iterations: number of 3-point hypotheses.
        max_eval_points: hypotheses are scored on at most this many random points (None:
            always on all points).
        axis: optional (3,) unit vector; with ``max_tilt_deg`` < 90, only planes whose
            normal is within ``max_tilt_deg`` of +/- ``axis`` are accepted (ground planes).
        max_tilt_deg: the tilt limit (degrees), for the hypotheses and the refined planes.
        refine_iterations: least-squares refinements on the inliers (the inliers are
            recomputed after each).
        min_hypothesis_inliers: None is returned when the best hypothesis has fewer inliers
            among the scored points.
        tilt_fallback: what a refinement whose normal leaves the tilt limit does (it ends the
            refinement): ``"keep"`` the plane as it was, or ``"through_inliers"``: keep the
            normal, move the plane through the inliers' centroid.

    Returns:
        ``(normal (3,), d, inliers (N,) bool)`` with ``normal . p = d`` (the normal's sign is
        arbitrary) and the inliers of that plane, or None when fewer than 3 points, no valid
        hypothesis, or too few inliers.
    """
    if tilt_fallback not in TILT_FALLBACKS:
        raise ConfigError(
            f"plane fit: tilt_fallback must be one of {TILT_FALLBACKS}, got {tilt_fallback!r}"
        )
    n = len(points)
    if n < 3:
        return None
    normals, d = _hypotheses(points, rng, n_iterations, axis, max_tilt_deg)
    if len(normals) == 0:
        return None
    scored_all = max_eval_points is None or n <= max_eval_points
    scored = points if scored_all else points[rng.integers(0, n, max_eval_points)]
    # (M, K) n . p; a product by a contiguous (3, K) copy: ~15x faster than the einsum
    # (or a product by the transposed view) on this numpy
    products = scored @ np.ascontiguousarray(normals.T)
    counts = _inlier_counts(products, d, threshold_m)  # of |products - d| < threshold_m
    best = int(np.argmax(counts))
    if counts[best] < min_hypothesis_inliers:
        return None
    normal, d_best = normals[best], float(d[best])
    if scored_all:
        inliers = np.abs(products[:, best] - d[best]) < threshold_m
    else:
        inliers = _inliers(points, normal, d_best, threshold_m)
    tilt_axis = axis if axis is not None and max_tilt_deg < 90.0 else None
    return _refine(
        points,
        (normal, d_best, inliers),
        threshold_m,
        refine_iterations,
        tilt_axis,
        max_tilt_deg,
        tilt_fallback,
    )


@njit
def _inlier_counts(products, d, threshold):
    """(K,) int64: per column k of the (M, K) ``products`` (points . normals), the points
    with ``|products[:, k] - d[k]| < threshold`` (the same operations as numpy's, in one
    pass instead of four)."""
    m, k = products.shape
    counts = np.zeros(k, np.int64)
    for i in range(m):
        for j in range(k):
            if abs(products[i, j] - d[j]) < threshold:
                counts[j] += 1
    return counts


def _inliers(points: np.ndarray, normal: np.ndarray, d: float, threshold_m: float) -> np.ndarray:
    """(N,) bool: the points within ``threshold_m`` of the plane ``normal . p = d``."""
    return np.abs(dot3(points, normal) - d) < threshold_m


def _refine(points, plane, threshold_m, iterations, tilt_axis, max_tilt_deg, tilt_fallback):
    """Least-squares refinements of ``plane`` = (normal, d, inliers) on its inliers (see
    :func:`fit_plane_ransac`); ``tilt_axis`` None: no tilt limit."""
    normal, d, inliers = plane
    cos_tilt = np.cos(np.radians(max_tilt_deg))
    for _ in range(iterations):
        if inliers.sum() < 3:
            break
        refined, d_ref = fit_plane_lsq(points[inliers])
        if tilt_axis is not None and abs(refined @ tilt_axis) < cos_tilt:
            if tilt_fallback == "through_inliers":
                d = float(normal @ points[inliers].mean(axis=0))
                inliers = _inliers(points, normal, d, threshold_m)
            break
        normal, d = refined, d_ref
        inliers = _inliers(points, normal, d, threshold_m)
    return normal, d, inliers


def fit_ground_ransac(
    points: np.ndarray,
    up: np.ndarray,
    threshold_m: float,
    max_tilt_deg: float,
    rng: np.random.Generator,
    n_iterations: int,
    max_eval_points: int | None = 3000,
    refine_iterations: int = 2,
    min_hypothesis_inliers: float = 0.0,
    tilt_fallback: str = "keep",
) -> tuple[np.ndarray, float, np.ndarray] | None:
    """The ground: a RANSAC plane whose normal lies within ``max_tilt_deg`` of ``up``.

    Args:
        points: (N, 3) float64 metres, the ground candidates (e.g. the lower points).
        up: (3,) unit "up" direction of the frame.
        threshold_m, max_tilt_deg, rng, n_iterations, max_eval_points, refine_iterations,
            min_hypothesis_inliers, tilt_fallback: as in :func:`fit_plane_ransac`.

    Returns:
        ``(normal (3,), d, inliers (N,) bool)`` with ``normal . up >= 0`` (so ``points @
        normal - d`` is the height above the ground), or None (see :func:`fit_plane_ransac`).
    """
    fit = fit_plane_ransac(
        points,
        threshold_m,
        rng,
        n_iterations=n_iterations,
        max_eval_points=max_eval_points,
        axis=up,
        max_tilt_deg=max_tilt_deg,
        refine_iterations=refine_iterations,
        min_hypothesis_inliers=min_hypothesis_inliers,
        tilt_fallback=tilt_fallback,
    )
    if fit is None:
        return None
    normal, d, inliers = fit
    if normal @ up < 0:
        normal, d = -normal, -d
    return normal, d, inliers
