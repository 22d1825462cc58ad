"""Ground rejection: one RANSAC plane near the sensor's "down", refined by least squares."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.geometry import dot3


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
    """Fit the ground plane to (N, 3) LiDAR points.

    Returns:
        (4,) plane ``[a, b, c, d]`` with unit normal (a, b, c) along ``up`` so that
        ``height = points @ n + d`` is the height above ground, or None when no plane within
        ``max_tilt_deg`` of ``up`` holds enough points.
    """
    up = np.asarray(settings.up, dtype=np.float64)
    up /= np.linalg.norm(up)
    if points.shape[0] < 50:
        return None
    height = dot3(points, up)
    # Candidates: the lower part of the cloud (the ground is below most objects).
    low = np.flatnonzero(height <= np.percentile(height, 40))
    rng = np.random.default_rng(seed)
    if low.size > settings.sample:
        low = rng.choice(low, settings.sample, replace=False)
    cand = points[low]
    cos_tilt = np.cos(np.radians(settings.max_tilt_deg))
    best, best_count = None, 0
    triples = rng.integers(0, cand.shape[0], size=(settings.iterations, 3))
    p0, p1, p2 = cand[triples[:, 0]], cand[triples[:, 1]], cand[triples[:, 2]]
    normals = np.cross(p1 - p0, p2 - p0)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    normals[ok] /= norms[ok, None]
    normals *= np.sign(normals @ up)[:, None]
    ok &= normals @ up >= cos_tilt
    if not ok.any():
        return None
    normals, p0 = normals[ok], p0[ok]
    d = -(normals * p0).sum(axis=1)
    dist = np.abs(np.einsum("nk,pk->np", cand, normals) + d)  # (n_cand, n_planes), no BLAS
    counts = (dist < settings.inlier_m).sum(axis=0)
    k = int(np.argmax(counts))
    best_count = int(counts[k])
    if best_count < max(30, 0.05 * cand.shape[0]):
        return None
    inliers = cand[dist[:, k] < settings.inlier_m]
    # Least-squares refinement on the inliers.
    centroid = inliers.mean(axis=0)
    _, _, vt = np.linalg.svd(inliers - centroid, full_matrices=False)
    n = vt[2] * np.sign(vt[2] @ up)
    if n @ up < cos_tilt:
        n = normals[k]
    best = np.append(n, -n @ centroid)
    return best


def ground_mask(points: np.ndarray, plane: np.ndarray | None, clearance_m: float) -> np.ndarray:
    """(N,) bool: True for points on the ground (below ``clearance_m`` above the plane)."""
    if plane is None:
        return np.zeros(points.shape[0], dtype=bool)
    return dot3(points, plane[:3]) + plane[3] < clearance_m
