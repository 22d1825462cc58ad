"""Box areas, intersections, IoU and (class-wise) NMS."""

from __future__ import annotations

import numpy as np

from lidarcam.detectors.nms import batched_nms, box_area, box_intersection, box_iou, nms


def test_iou_and_nms(rng):
    a = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30]], float)
    np.testing.assert_allclose(box_iou(a, a)[0], [1.0, 50 / 150, 0.0])
    keep = nms(a, np.array([0.5, 0.9, 0.8]), iou=0.3)
    assert keep.tolist() == [1, 2]  # box 0 overlaps the better box 1 by 0.33 > 0.3
    assert nms(a, np.array([0.5, 0.9, 0.8]), iou=0.4).tolist() == [1, 2, 0]
    boxes = np.tile(rng.uniform(0, 100, (1, 4)).cumsum(axis=1), (6, 1))  # 6 identical boxes
    classes = np.array([0, 0, 1, 1, 2, 2])
    assert sorted(batched_nms(boxes, rng.uniform(size=6), classes, 0.5) // 2) == [0, 1, 2]
    assert batched_nms(np.zeros((0, 4)), np.zeros(0), np.zeros(0), 0.5).size == 0


def test_areas_and_intersections_of_inverted_and_disjoint_boxes():
    boxes = np.array([[0, 0, 10, 5], [10, 0, 0, 5], [2, 1, 4, 3]], float)  # second inverted
    assert box_area(boxes).tolist() == [50.0, 0.0, 4.0]
    inter = box_intersection(boxes[:1], boxes)
    assert inter.shape == (1, 3) and inter[0].tolist() == [50.0, 0.0, 4.0]
    assert box_iou(boxes[1:2], boxes[1:2]).tolist() == [[0.0]]  # empty union: 0, not NaN
    assert nms(np.zeros((0, 4)), np.zeros(0), 0.5).tolist() == []


def test_equal_scores_keep_the_first_box():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10]], float)
    assert nms(boxes, np.array([0.7, 0.7]), iou=0.5).tolist() == [0]
