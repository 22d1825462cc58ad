"""Output layouts recognised from the output shapes, and their decoders."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.detectors import LAYOUTS, identify_layout
from lidarcam.detectors.layouts import NANODET_BINS, per_image_shape
from lidarcam.errors import ConfigError, DataError

HW = (320, 320)
CELLS = 40 * 40 + 20 * 20 + 10 * 10  # strides 8, 16, 32 on 320 x 320


@pytest.mark.parametrize(
    ("shapes", "name", "classes"),
    [
        ([(1, 84, CELLS)], "yolov8", 80),
        ([(1, 3 * CELLS, 85)], "yolov5", 80),
        ([(1, 300, 6)], "end2end", 0),
        ([(20 * 20 + 10 * 10, 15 + 3)], "yolo-fastestv2", 3),
        ([(1, CELLS + 5 * 5, 80 + 4 * NANODET_BINS)], "nanodet-plus", 80),
        (
            [(1, n, c) for n in (1600, 400, 100) for c in (80, 4 * NANODET_BINS)],
            "nanodet",
            80,
        ),
    ],
)
def test_each_layout_is_recognised(shapes, name, classes):
    layout = identify_layout(shapes, HW)
    assert (layout.name, layout.num_classes, layout.input_hw) == (name, classes, HW)
    assert layout.name in LAYOUTS and layout.needs_nms == (name != "end2end")


def test_nanodet_roles_pair_each_stride():
    shapes = [(1, n, c) for n in (1600, 400, 100) for c in (80, 4 * NANODET_BINS)]
    assert identify_layout(shapes, HW).output_roles == ((0, 1), (2, 3), (4, 5))


def test_forced_unknown_and_unmatched_layouts():
    with pytest.raises(ConfigError, match="layout 'ssd': expected 'auto' or one of"):
        identify_layout([(1, 84, CELLS)], HW, layout="ssd")
    with pytest.raises(ConfigError, match=r"m\.onnx: layout 'yolov5' does not fit the outputs"):
        identify_layout([(1, 84, CELLS)], HW, layout="yolov5", source="m.onnx")
    with pytest.raises(DataError, match=r"m\.onnx: outputs \[\? \[1, 7, 9\]\] for input 320x320"):
        identify_layout([(1, 7, 9)], HW, source="m.onnx")


def test_yolov8_decode_thresholds_and_converts_to_corners():
    out = np.zeros((6, CELLS), np.float32)  # 4 box rows + 2 classes
    out[:4, 0] = (100, 50, 20, 10)  # cx, cy, w, h
    out[5, 0] = 0.9
    out[4, 1] = 0.1  # below the threshold
    layout = identify_layout([(1, 6, CELLS)], HW)
    boxes, scores, classes = layout.decode([out], conf=0.25)
    np.testing.assert_allclose(boxes, [[90, 45, 110, 55]])
    assert scores.tolist() == pytest.approx([0.9]) and classes.tolist() == [1]


def test_per_image_shape():
    assert per_image_shape((1, 84, 2100)) == (84, 2100)
    assert per_image_shape((500, 18)) == (500, 18)
