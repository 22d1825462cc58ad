"""Camera-vs-LiDAR figures: the mono frame drawing."""

from __future__ import annotations

import numpy as np

from lidarcam.bench.camera_vs_lidar_figures import draw_mono_frame
from lidarcam.datasets.kitti import parse_label_line
from lidarcam.fusion.camera_range import CameraRangeEstimate


def test_draw_mono_frame_colours_by_reliability_and_keeps_the_input():
    image = np.zeros((120, 200, 3), np.uint8)
    labels = [
        parse_label_line("Car 0 0 0 20 40 80 100 1.5 1.8 3.7 0 1.5 12 0"),
        parse_label_line("Car 0 0 0 120 40 180 100 1.5 1.8 3.7 3 1.5 12 0"),
    ]
    good = CameraRangeEstimate(11.0, None, "auto", 0, True)
    bad = CameraRangeEstimate(None, None, "auto", 0, False)
    results = {"ground": [good, bad], "height": [good, bad], "auto": [good, bad]}
    canvas = draw_mono_frame(image, labels, results)
    assert image.max() == 0 and canvas.shape == image.shape
    assert tuple(canvas[70, 20]) == (0, 220, 0)  # left edge of the reliable box: green
    assert tuple(canvas[70, 120]) == (0, 140, 255)  # the unreliable one: orange
