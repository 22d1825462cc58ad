"""Per-ring range corrections: applying them to clouds, the rings of a LiDAR board, when the
clouds have rings (the estimate itself: test_joint.py and test_pipeline.py)."""

from __future__ import annotations

import numpy as np

from lidarcam.calibration.extraction import CaptureOutcome
from lidarcam.calibration.ring_corrections import has_rings
from lidarcam.clouds import PointCloud


def test_ring_corrections_apply_and_board_rings():
    from lidarcam.calibration.features import LidarBoard
    from lidarcam.calibration.ring_corrections import board_rings
    from lidarcam.clouds import PointCloud, correct_ring_ranges

    xyz = np.array([[2.0, 0, 0], [0, 3.0, 0], [1.0, 1.0, 1.0], [0, 0, 0]])
    cloud = PointCloud(xyz, {"ring": np.array([0, 1, 2, 1], np.uint16)})
    out = correct_ring_ranges(cloud, {0: 0.1, 1: -0.2})
    assert np.allclose(out.xyz[:2], [[2.1, 0, 0], [0, 2.8, 0]])
    assert np.allclose(out.xyz[2:], xyz[2:])  # ring 2 has no correction; the origin stays
    assert out.fields is cloud.fields and np.allclose(cloud.xyz, xyz)  # the input is kept
    board = LidarBoard(
        xyz[:3], np.array([1.0, 0, 0]), xyz[0], np.zeros((4, 3)),
        np.array([[0.1, 3.0, 0], [2.0, 0.05, 0]]), 3, 0.0,
        indices=np.array([0, 1, 2]),
    )  # fmt: skip
    rings, edge_rings = board_rings(cloud, board)
    assert rings.tolist() == [0, 1, 2] and edge_rings.tolist() == [1, 0]


def test_has_rings_needs_a_ring_field_on_every_cloud_with_features():
    with_ring = PointCloud(np.zeros((2, 3)), {"ring": np.zeros(2, np.uint16)})
    without = PointCloud(np.zeros((2, 3)))
    feats = object()  # only "has features" matters here

    def outcome(cloud, features=feats):
        return CaptureOutcome("c", None, None, features=features, cloud=cloud)

    assert has_rings([outcome(with_ring), outcome(without, None)])
    assert not has_rings([outcome(with_ring), outcome(without)])
    assert not has_rings([outcome(with_ring, None)])  # no capture with features
