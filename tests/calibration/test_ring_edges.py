"""Ring end points on a board: half an azimuth step outward, half a beam footprint inward,
the in-plane ring spacing."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.calibration.ring_edges import ring_edge_points


def test_ring_edge_points_compensate_half_a_step():
    xs = np.arange(0.005, 0.6, 0.01)  # true edges at 0 and 0.6, samples 1 cm apart
    q = np.concatenate(
        [np.stack([xs, np.zeros_like(xs)], 1), np.stack([xs, np.full_like(xs, 0.1)], 1)]
    )
    rings = np.repeat([0, 1], len(xs))
    azimuth = -q[:, 0]  # any monotonic order along the ring
    edges, index, spacing = ring_edge_points(q, azimuth, rings, compensation=0.5)
    assert edges.shape == (4, 2) and len(index) == 4
    np.testing.assert_allclose(np.sort(edges[:, 0]), [0.0, 0.0, 0.6, 0.6], atol=1e-9)
    np.testing.assert_allclose(np.sort(q[index, 0]), [0.005, 0.005, 0.595, 0.595])
    assert spacing == pytest.approx(0.1)


def test_no_compensation_keeps_the_raw_end_points():
    xs = np.arange(0.005, 0.6, 0.01)
    q = np.stack([xs, np.zeros_like(xs)], 1)
    edges, index, spacing = ring_edge_points(q, xs, np.zeros(len(xs), int), compensation=0.0)
    np.testing.assert_allclose(edges, q[index])
    assert np.isnan(spacing)  # one ring: no spacing


def test_rings_with_one_point_give_no_edges():
    q = np.array([[0.0, 0.0], [0.0, 0.1]])
    edges, index, spacing = ring_edge_points(q, np.zeros(2), np.array([0, 1]))
    assert edges.shape == (0, 2) and index.shape == (0,) and np.isnan(spacing)


def test_beam_footprint_moves_ring_ends_inward():
    """A ring across a board 2.5 m away, 0.2 deg azimuth step: thin rays move each end out by
    half a step (4.36 mm); a 3 mrad beam moves it back in by half its footprint (3.75 mm)."""
    step = np.radians(0.2)
    azimuth = np.arange(-0.1, 0.1, step)
    points_q = np.stack([2.5 * np.tan(azimuth), np.zeros_like(azimuth)], axis=1)
    rings = np.zeros(azimuth.size, dtype=int)
    thin, _, _ = ring_edge_points(points_q, azimuth, rings, 0.5, 0.0)
    wide, _, _ = ring_edge_points(points_q, azimuth, rings, 0.5, 3.0e-3)
    ends = points_q[[0, -1], 0]
    out_thin = np.abs(np.sort(thin[:, 0])) - np.abs(np.sort(ends))
    out_wide = np.abs(np.sort(wide[:, 0])) - np.abs(np.sort(ends))
    np.testing.assert_allclose(out_thin, 4.365e-3, atol=2e-4)
    np.testing.assert_allclose(out_thin - out_wide, 3.75e-3, atol=2e-4)
