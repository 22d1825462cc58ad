"""The Detection record and its array conversions."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.detectors import Detection, detections_from_arrays, detections_to_arrays
from lidarcam.errors import DataError


def test_geometry_and_dict():
    d = Detection((10.0, 20.0, 40.0, 30.0), 0.75, 2, "car")
    assert (d.width_px, d.height_px, d.area_px, d.center_px) == (30.0, 10.0, 300.0, (25.0, 25.0))
    assert Detection((5.0, 5.0, 1.0, 9.0), 0.5, 0, "x").area_px == 0.0  # inverted: no area
    assert d.to_dict() == {
        "box_xyxy": [10.0, 20.0, 40.0, 30.0],
        "score": 0.75,
        "class_id": 2,
        "label": "car",
    }


def test_arrays_round_trip_and_names(rng):
    boxes = np.sort(rng.uniform(0, 100, (5, 4)), axis=1)
    scores = rng.uniform(size=5)
    ids = np.array([0, 1, 2, 1, 7])
    dets = detections_from_arrays(boxes, scores, ids, ["person", "bicycle", "car"])
    assert [d.label for d in dets] == ["person", "bicycle", "car", "bicycle", "class7"]
    back_boxes, back_scores = detections_to_arrays(dets)
    np.testing.assert_array_equal(back_boxes, boxes)
    np.testing.assert_array_equal(back_scores, scores)
    empty_boxes, empty_scores = detections_to_arrays([])
    assert empty_boxes.shape == (0, 4) and empty_scores.shape == (0,)


def test_mismatched_counts():
    with pytest.raises(DataError, match="2 boxes, 1 scores and 2 class ids; expected equal"):
        detections_from_arrays(np.zeros((2, 4)), [0.5], [0, 1], ["a", "b"])
