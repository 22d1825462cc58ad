"""Detections over image files: the report, a bad file skipped, the drawings."""

from __future__ import annotations

import numpy as np

from lidarcam.detectors import Detection
from lidarcam.detectors.files import detect_files, draw_detections
from lidarcam.io import write_image


def test_draw_detections_leaves_input_untouched():
    img = np.zeros((50, 80, 3), np.uint8)
    out = draw_detections(img, [Detection((10, 10, 40, 30), 0.9, 2, "car")])
    assert img.sum() == 0 and out[10:31, 10].any()


class FakeDetector:
    """One fixed detection per image."""

    def __call__(self, image, source="image"):
        return [Detection((1.0, 2.0, 5.0, 6.0), 0.8, 0, "car")]

    def describe(self):
        return {"model": "fake"}


def test_report_lists_every_file_and_skips_a_bad_one(tmp_path):
    good = write_image(tmp_path / "a.png", np.zeros((8, 10, 3), np.uint8))
    report = detect_files(FakeDetector(), [good, tmp_path / "none.png"], tmp_path / "draw")
    assert report["detector"] == {"model": "fake"} and report["failed"] == 1
    first, second = report["images"]
    assert (first["width"], first["height"], first["error"]) == (10, 8, None)
    assert first["detections"] == [
        {"box_xyxy": [1.0, 2.0, 5.0, 6.0], "score": 0.8, "class_id": 0, "label": "car"}
    ]
    assert "image file not found" in second["error"] and second["detections"] == []
    assert [p.name for p in (tmp_path / "draw").iterdir()] == ["a_detections.png"]
