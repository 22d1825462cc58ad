"""Ground rejection: one RANSAC plane near the sensor's "down", refined by least squares.

The plane comes from the core fitter (:func:`lidarcam.plane.fit_ground_ransac`, planes
``n . p = d``); at this module's boundary it is the (4,) array ``[a, b, c, e]`` with
``a x + b y + c z + e = 0`` (``e = -d``), the form the fusion code consumes.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from lidarcam.fusion.arrays import percentile_linear, take_rows
from lidarcam.jit import njit
from lidarcam.plane import fit_ground_ransac

MIN_POINTS = 50  # fewer points: no ground fit
MIN_INLIERS = 30  # the best hypothesis needs this many inliers (and 5 % of the candidates)
MIN_INLIER_SHARE = 0.05
CANDIDATE_PERCENTILE = 40  # the ground candidates: points up to this height percentile


@dataclass(frozen=True)
class GroundSettings:
    """Settings of the ground-plane fit (LiDAR frame, metres).

    Attributes:
        up: the LiDAR's up direction (x forward, y left, z up for most sensors).
        max_tilt_deg: the ground normal must be within this angle of ``up``.
        inlier_m: RANSAC inlier band around the plane.
        clearance_m: points less than this above the plane count as ground.
        iterations: RANSAC iterations.
        sample: at most this many candidate points are used for the fit.
    """

    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    max_tilt_deg: float = 15.0
    inlier_m: float = 0.08
    clearance_m: float = 0.2
    iterations: int = 32
    sample: int = 1500


def fit_ground_plane(
    points: np.ndarray, settings: GroundSettings = GroundSettings(), seed: int = 0
) -> np.ndarray | None:
    """Fit the ground plane to (N, 3) float64 LiDAR points (metres).

    The candidates are the lower 40 % of the points along ``up`` (at most ``sample`` of
    them, drawn at random); the plane is their tilt-limited RANSAC plane, refined once by
    least squares (a refined normal beyond ``max_tilt_deg`` keeps the hypothesis' normal,
    through the inliers' centroid).

    Returns:
        (4,) float64 plane ``[a, b, c, e]`` with unit normal (a, b, c) along ``up`` so that
        ``height = points @ (a, b, c) + e`` is the height above ground (metres), or None
        when there are fewer than 50 points or no plane within ``max_tilt_deg`` of ``up``
        holds enough points.
    """
    up = np.asarray(settings.up, dtype=np.float64)
    up /= np.linalg.norm(up)
    if points.shape[0] < MIN_POINTS:
        return None
    height = _heights(points, up, 0.0)
    # Candidates: the lower part of the cloud (the ground is below most objects).
    low = np.flatnonzero(height <= percentile_linear(height, CANDIDATE_PERCENTILE))
    rng = _seeded(seed)
    if low.size > settings.sample:
        low = rng.choice(low, settings.sample, replace=False)
    cand = take_rows(points, low)
    fit = fit_ground_ransac(
        cand,
        up,
        settings.inlier_m,
        settings.max_tilt_deg,
        rng,
        n_iterations=settings.iterations,
        max_eval_points=None,
        refine_iterations=1,
        min_hypothesis_inliers=max(MIN_INLIERS, MIN_INLIER_SHARE * cand.shape[0]),
        tilt_fallback="through_inliers",
    )
    if fit is None:
        return None
    normal, d, _ = fit
    return np.append(normal, -d)  # n . p = d  ->  n . p + e = 0


_GENERATORS = threading.local()


def _seeded(seed: int) -> np.random.Generator:
    """``np.random.default_rng(seed)``, the same draws, at less cost: a new generator hashes
    its seed (~45 us, per frame); this thread's generator for ``seed`` is reset to its
    seeded state instead (~2 us)."""
    by_seed = getattr(_GENERATORS, "by_seed", None)
    if by_seed is None:
        by_seed = _GENERATORS.by_seed = {}
    if seed not in by_seed:
        generator = np.random.default_rng(seed)
        by_seed[seed] = (generator, generator.bit_generator.state)
    generator, state = by_seed[seed]
    generator.bit_generator.state = state
    return generator


def ground_mask(points: np.ndarray, plane: np.ndarray | None, clearance_m: float) -> np.ndarray:
    """(N,) bool: True for points on the ground (below ``clearance_m`` above the plane).

    ``plane`` is the (4,) ``[a, b, c, e]`` of :func:`fit_ground_plane` (or None: no ground).
    """
    if plane is None:
        return np.zeros(points.shape[0], dtype=bool)
    return _heights(points, plane[:3], float(plane[3])) < clearance_m


@njit
def _heights(points, normal, offset):
    """(N,) ``points[:, :3] @ normal + offset`` in float64, as ``dot3(points, normal) +
    offset`` (the same operations in the same order: the same values), in one pass."""
    out = np.empty(points.shape[0])
    n0, n1, n2 = normal[0], normal[1], normal[2]
    for i in range(points.shape[0]):
        x, y, z = np.float64(points[i, 0]), np.float64(points[i, 1]), np.float64(points[i, 2])
        out[i] = x * n0 + y * n1 + z * n2 + offset
    return out
