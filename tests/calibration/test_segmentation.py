"""Sweep segmentation: rings from elevation, Euclidean and scan-line clustering, angles."""

from __future__ import annotations

import numpy as np

from lidarcam.calibration.segmentation import (
    azimuth_rad,
    elevation_rad,
    euclidean_clusters,
    ring_labels,
    rings_from_elevation,
    scan_clusters,
)

VLP16_ELEVATIONS_DEG = np.arange(-15.0, 16.0, 2.0)


def ring_patch(r: float = 3.0, seed: int = 0) -> np.ndarray:
    """(800, 3) points: 16 VLP-16 rings of 50 points 0.2 deg apart, r metres away."""
    rng = np.random.default_rng(seed)
    el = np.radians(np.repeat(VLP16_ELEVATIONS_DEG, 50) + rng.normal(0, 0.02, 800))
    az = np.tile(np.radians(np.arange(50) * 0.2), 16)
    return np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], 1)


def test_rings_from_elevation_and_scan_clusters():
    pts = ring_patch()
    labels = rings_from_elevation(pts, gap_deg=0.3)
    np.testing.assert_array_equal(labels, np.repeat(np.arange(16), 50))
    far = pts * 2.0  # same directions, 3 m further: a separate cluster
    lab, n = scan_clusters(np.vstack([pts, far]), np.radians(1), np.radians(2.5), 0.15)
    assert n == 2 and len(np.unique(lab[:800])) == 1 and lab[0] != lab[-1]
    rings = np.tile(np.repeat(np.arange(16), 50), 2)  # scan-line graph, two returns per ray
    lab_r, n_r = scan_clusters(np.vstack([pts, far]), np.radians(1), np.radians(2.5), 0.15, rings)
    assert n_r == 2 and np.array_equal(lab_r == lab_r[0], lab == lab[0])


def test_scan_clusters_split_when_rings_are_further_apart_than_the_tolerance():
    pts = ring_patch()
    lab, n = scan_clusters(pts, np.radians(1), np.radians(1.0), 0.15)
    assert n == 16  # 2 deg between rings, 1 deg tolerance: every ring alone
    rings = rings_from_elevation(pts, 0.3)
    assert all(len(np.unique(rings[lab == k])) == 1 for k in range(n))


def test_euclidean_clusters_are_ordered_by_size():
    rng = np.random.default_rng(1)
    small = rng.normal(0, 0.01, (10, 3))
    large = rng.normal(0, 0.01, (30, 3)) + [5.0, 0.0, 0.0]
    labels, n = euclidean_clusters(np.vstack([small, large]), 0.2)
    assert n == 2
    np.testing.assert_array_equal(labels, np.r_[np.ones(10, int), np.zeros(30, int)])
    empty, n_empty = euclidean_clusters(np.zeros((0, 3)), 0.2)
    assert n_empty == 0 and empty.shape == (0,)


def test_ring_labels_prefer_the_ring_field():
    pts = ring_patch()
    field = np.repeat(np.arange(16, dtype=np.uint16)[::-1], 50)
    np.testing.assert_array_equal(ring_labels(pts, field, 0.3), field.astype(np.int64))
    assert ring_labels(pts, field, 0.3).dtype == np.int64
    np.testing.assert_array_equal(ring_labels(pts, None, 0.3), rings_from_elevation(pts, 0.3))
    assert rings_from_elevation(np.zeros((0, 3)), 0.3).shape == (0,)


def test_azimuth_and_elevation():
    pts = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 2.0], [-1.0, 0.0, -1.0]])
    np.testing.assert_allclose(azimuth_rad(pts), [0.0, np.pi / 2, np.pi])
    np.testing.assert_allclose(elevation_rad(pts), [0.0, np.pi / 4, -np.pi / 4])
