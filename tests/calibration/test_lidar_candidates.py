"""Board candidates: one planar piece evaluated as a board (plane, rings, edges, rectangle,
size checks), the search over clusters, the rectangle's corners."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.board import Board
from lidarcam.calibration.lidar_candidates import (
    candidate_corners,
    evaluate_piece,
    fit_and_check,
    planar_candidates,
)
from lidarcam.calibration.lidar_settings import LidarBoardSettings
from lidarcam.calibration.segmentation import scan_clusters

BOARD = Board((5, 7), 0.095, (0.61, 0.85))
SETTINGS = LidarBoardSettings()
UP = np.array([0.0, 0.0, 1.0])


def panel(centre, width, height, roll_deg=0.0):
    """A rectangle facing the sensor: centre (3,), in-plane axes u, v (rolled), half sizes."""
    centre = np.asarray(centre, dtype=np.float64)
    normal = -np.array([centre[0], centre[1], 0.0]) / np.hypot(centre[0], centre[1])
    horiz = np.cross(UP, normal)
    r = np.radians(roll_deg)
    u, v = np.cos(r) * horiz + np.sin(r) * UP, -np.sin(r) * horiz + np.cos(r) * UP
    return centre, u, v, width / 2, height / 2


def cast(panels, seed=0, noise_m=0.005):
    """16 rings (-15..15 deg), 0.2 deg azimuth steps: (N, 3) hits, (N,) ring, (N,) panel id."""
    rng = np.random.default_rng(seed)
    el = np.radians(np.arange(-15.0, 16.0, 2.0))
    az = np.radians(np.arange(-60.0, 60.0, 0.2))
    ee, aa = np.meshgrid(el, az, indexing="ij")
    dirs = np.stack([np.cos(ee) * np.cos(aa), np.cos(ee) * np.sin(aa), np.sin(ee)], -1)
    dirs, ring = dirs.reshape(-1, 3), np.repeat(np.arange(16), len(az))
    t_best, hit = np.full(len(dirs), np.inf), np.full(len(dirs), -1)
    for k, (c, u, v, hu, hv) in enumerate(panels):
        n = np.cross(u, v)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (c @ n) / (dirs @ n)
        p = dirs * t[:, None] - c
        inside = (np.abs(p @ u) <= hu) & (np.abs(p @ v) <= hv) & (t > 0) & (t < t_best)
        t_best[inside], hit[inside] = t[inside], k
    keep = hit >= 0
    r = t_best[keep] + rng.normal(0, noise_m, keep.sum())
    return dirs[keep] * r[:, None], ring[keep], hit[keep]


def board_piece(roll_deg=45.0):
    centre = np.array([3.0, 0.2, 0.0])
    pts, ring, _ = cast([panel(centre, 0.61, 0.85, roll_deg)])
    return pts, ring, centre


def test_a_board_piece_passes_the_screening_fit():
    pts, ring, centre = board_piece()
    cand = evaluate_piece(pts, np.arange(len(pts)), 0, ring, BOARD, SETTINGS, UP)
    assert cand.size_ok and cand.size_reason == "" and not cand.refined
    assert cand.n_points == len(pts) and cand.n_rings >= 8
    assert np.linalg.norm(cand.centre - centre) < 0.03
    assert cand.normal @ centre - cand.d == pytest.approx(0.0, abs=0.01)  # n . p = d
    assert cand.d < 0  # the normal points to the sensor (the origin is on its positive side)
    assert len(cand.edges_q) == 2 * cand.n_rings and cand.fit_rms_m < 0.01


def test_the_full_fit_and_the_corners():
    pts, ring, centre = board_piece()
    cand = evaluate_piece(pts, np.arange(len(pts)), 0, ring, BOARD, SETTINGS, UP, n_refine=2)
    assert cand.refined and cand.size_ok
    assert np.linalg.norm(cand.centre - centre) < 0.01
    corners = candidate_corners(cand, BOARD)
    assert corners.shape == (4, 3)
    np.testing.assert_allclose(corners.mean(axis=0), cand.centre, atol=1e-12)
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    np.testing.assert_allclose(np.sort(sides), [0.61, 0.61, 0.85, 0.85], atol=1e-9)
    # counter-clockwise seen from the sensor (the normal points to it)
    assert np.cross(corners[1] - corners[0], corners[2] - corners[1]) @ cand.normal > 0


def test_fit_and_check_rejects_a_wrong_size():
    pts, ring, _ = board_piece()
    cand = evaluate_piece(pts, np.arange(len(pts)), 0, ring, BOARD, SETTINGS, UP)
    small = Board((5, 7), 0.06, (0.4, 0.55))
    fit_and_check(cand, small, SETTINGS, n_refine=1)
    assert not cand.size_ok and cand.size_reason.startswith("too large")


def test_pieces_too_large_or_too_small():
    wall, ring_w, _ = cast([panel((4.0, 0.0, 0.0), 3.0, 2.0)])
    big = evaluate_piece(wall, np.arange(len(wall)), 0, ring_w, BOARD, SETTINGS, UP)
    assert not big.size_ok and big.size_reason.startswith("too large (diameter")
    tile, ring_t, _ = cast([panel((2.0, 0.0, 0.0), 0.3, 0.3, 45.0)])
    small = evaluate_piece(tile, np.arange(len(tile)), 0, ring_t, BOARD, SETTINGS, UP)
    assert not small.size_ok and small.size_reason.startswith("too small")


def test_one_ring_is_no_board():
    pts, ring, _ = board_piece()
    one = np.flatnonzero(ring == np.bincount(ring).argmax())
    cand = evaluate_piece(pts, one, 0, ring, BOARD, SETTINGS, UP)
    assert not cand.size_ok and cand.size_reason == "fewer than 2 rings" and cand.rect is None


def test_search_finds_the_board_beside_a_wall():
    board = panel((3.0, 1.0, 0.0), 0.61, 0.85, 30.0)
    wall = panel((6.0, -2.0, 0.0), 3.0, 2.0)
    pts, ring, hit = cast([board, wall], seed=3)
    labels, n = scan_clusters(pts, np.radians(1.0), np.radians(2.5), 0.15, ring)
    cands = planar_candidates(pts, labels, n, ring, BOARD, SETTINGS, UP, np.random.default_rng(0))
    passing = [c for c in cands if c.size_ok]
    assert len(passing) == 1
    found = passing[0]
    assert np.isin(found.index, np.flatnonzero(hit == 0)).all()
    assert found.cluster_size == (labels == found.cluster).sum()
    assert any(c.size_reason.startswith("too large") for c in cands)  # the wall
