"""coverage.png: ring elevations from a cloud, labels that do not overlap, the figure file."""

from __future__ import annotations

import numpy as np
from synthetic_features import BOARD, CAMERA, T_TRUE, board_pose

from lidarcam.calibration.coverage import plot_coverage, ring_elevations_deg, spread_labels
from lidarcam.clouds import PointCloud
from lidarcam.geometry import transform_points

VLP16_DEG = np.arange(-15.0, 16.0, 2.0)


def _ring_cloud(rng, with_ring: bool) -> PointCloud:
    az = rng.uniform(-np.pi, np.pi, (VLP16_DEG.size, 600))
    e = np.radians(VLP16_DEG)[:, None] + rng.normal(0, 1e-4, az.shape)
    r = rng.uniform(2.0, 20.0, az.shape)
    xyz = np.stack([r * np.cos(e) * np.cos(az), r * np.cos(e) * np.sin(az), r * np.sin(e)], -1)
    ring = np.repeat(np.arange(VLP16_DEG.size), az.shape[1])
    return PointCloud(xyz.reshape(-1, 3), {"ring": ring} if with_ring else {})


def test_ring_elevations_from_the_ring_field_or_the_histogram(rng):
    assert np.allclose(ring_elevations_deg(_ring_cloud(rng, True)), VLP16_DEG, atol=0.01)
    assert np.allclose(ring_elevations_deg(_ring_cloud(rng, False)), VLP16_DEG, atol=0.06)
    assert ring_elevations_deg(PointCloud(np.zeros((0, 3)))).size == 0


def test_forty_labels_on_one_spot_are_spread_apart():
    anchors = np.full((40, 2), 0.5)
    placed = spread_labels(anchors, min_dist=0.045)
    gaps = np.linalg.norm(placed[:, None] - placed[None], axis=2) + np.eye(40)
    assert gaps.min() > 0.8 * 0.045
    assert np.abs(placed - 0.5).max() < 0.3 and ((placed >= 0) & (placed <= 1)).all()


def test_coverage_png_with_both_fields_of_view_and_forty_boards(tmp_path, rng):
    boards = []
    for k in range(40):
        corners = transform_points(board_pose(rng), BOARD.outer_corner_points())
        boards.append((f"pose{k + 1}", corners, k % 7 != 0))
    path = plot_coverage(boards, tmp_path / "coverage.png", CAMERA, T_TRUE, VLP16_DEG)
    assert path.stat().st_size > 20_000
    # without a camera model or LiDAR: the top and side views only, still written
    small = plot_coverage(boards[:2], tmp_path / "small.png")
    assert small.stat().st_size > 5_000
