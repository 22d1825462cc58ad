"""Detector runtime on tiny ONNX models built here with onnx.helper (onnxruntime runs them).

Constant-output models check each layout's decoding, the score threshold, NMS and the exact
un-mapping of boxes; a "bright box" model (its output box is the bounding box of the bright
pixels of its input) checks letterbox/stretch pre-processing and tiling on real pixels.
"""

from __future__ import annotations

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper  # noqa: E402
from onnx_models import (  # noqa: E402
    _cells,
    bright_box_model,
    constant_model,
    count_session_runs,
    save_model,
)

from lidarcam.detectors import TileSettings, load_detector  # noqa: E402
from lidarcam.detectors.layouts import FASTEST_ANCHORS  # noqa: E402
from lidarcam.errors import ConfigError, DataError  # noqa: E402


def yolov8_output(boxes_cxcywh, class_scores, input_hw=(320, 320)):
    """[1, 4+C, N] with the given anchors first and zeros after."""
    n = _cells(*input_hw)
    boxes_cxcywh, class_scores = np.atleast_2d(boxes_cxcywh), np.atleast_2d(class_scores)
    out = np.zeros((1, 4 + class_scores.shape[1], n), dtype=np.float32)
    out[0, :4, : len(boxes_cxcywh)] = boxes_cxcywh.T
    out[0, 4:, : len(boxes_cxcywh)] = class_scores.T
    return out


def black(h, w):
    return np.zeros((h, w, 3), dtype=np.uint8)


# ------------------------------------------------------------------ ultralytics layouts


def test_yolov8_decode_threshold_nms_and_letterbox_unmapping(tmp_path):
    boxes = [
        [150, 160, 100, 80],  # class 0, 0.9
        [152, 160, 100, 80],  # duplicate, lower score: NMS removes it
        [60, 200, 40, 40],  # class 1, 0.6
        [250, 250, 20, 20],  # class 1, 0.2: below conf
    ]
    scores = [[0.9, 0.0], [0.8, 0.0], [0.0, 0.6], [0.0, 0.2]]
    path = constant_model(
        tmp_path / "v8.onnx",
        [yolov8_output(boxes, scores)],
        metadata={"names": "{0: 'car', 1: 'person'}", "task": "detect"},
    )
    det = load_detector(path, conf=0.3, tile="off")
    assert det.layout.name == "yolov8" and det.names == ("car", "person")
    # 640x320 image -> letterbox scale 0.5, 320x160, 80 px gray bars on top and bottom
    out = det(black(320, 640))
    assert [(d.label, round(d.score, 3)) for d in out] == [("car", 0.9), ("person", 0.6)]
    np.testing.assert_allclose(out[0].box_xyxy, [200, 80, 400, 240], atol=1e-3)
    np.testing.assert_allclose(out[1].box_xyxy, [80, 200, 160, 280], atol=1e-3)


def test_class_wise_and_agnostic_nms(tmp_path):
    boxes = [[150, 160, 100, 80], [151, 160, 100, 80]]
    path = constant_model(tmp_path / "v8.onnx", [yolov8_output(boxes, [[0.9, 0], [0, 0.8]])])
    keep_both = load_detector(path, tile="off", agnostic_iou=None, names=["car", "truck"])
    assert [d.label for d in keep_both(black(320, 320))] == ["car", "truck"]
    one = load_detector(path, tile="off", names=["car", "truck"])  # agnostic_iou 0.7
    assert [d.label for d in one(black(320, 320))] == ["car"]
    only_truck = load_detector(path, tile="off", names=["car", "truck"], classes=["truck"])
    assert [d.label for d in only_truck(black(320, 320))] == ["truck"]


def test_yolov5_objectness_times_class(tmp_path):
    n = 3 * _cells(320, 320)
    out = np.zeros((1, n, 5 + 3), dtype=np.float32)
    out[0, 0] = [100, 100, 40, 20, 0.9, 0.5, 0.1, 0.0]  # 0.45: kept
    out[0, 1] = [200, 200, 40, 20, 0.5, 0.0, 0.5, 0.0]  # 0.25: dropped
    det = load_detector(constant_model(tmp_path / "v5.onnx", [out]), conf=0.3, tile="off")
    assert det.layout.name == "yolov5" and det.layout.num_classes == 3
    (d,) = det(black(320, 320))
    assert d.class_id == 0 and d.score == pytest.approx(0.45, abs=1e-4)
    np.testing.assert_allclose(d.box_xyxy, [80, 90, 120, 110], atol=1e-3)


def test_end2end_has_no_nms_and_skips_padding_rows(tmp_path):
    out = np.zeros((1, 300, 6), dtype=np.float32)
    out[0, 0] = [10, 20, 110, 120, 0.95, 2]
    out[0, 1] = [40, 20, 140, 120, 0.85, 2]  # IoU 0.54 with row 0: NMS would drop it
    det = load_detector(
        constant_model(tmp_path / "e2e.onnx", [out], metadata={"end2end": "True"}), tile="off"
    )
    assert det.layout.name == "end2end" and not det.layout.needs_nms
    assert det.names[2] == "car"  # 80-class COCO default when nothing else is known
    out_dets = det(black(320, 320))
    assert [(d.label, d.box_xyxy) for d in out_dets] == [
        ("car", (10.0, 20.0, 110.0, 120.0)),
        ("car", (40.0, 20.0, 140.0, 120.0)),
    ]


def test_float16_model(tmp_path):
    out = yolov8_output([[160, 160, 64, 32]], [[0.75]])
    path = constant_model(tmp_path / "fp16.onnx", [out], dtype=np.float16)
    det = load_detector(path, tile="off", names=["thing"])
    (d,) = det(black(320, 320))
    assert d.label == "thing" and d.score == pytest.approx(0.75, abs=1e-3)
    np.testing.assert_allclose(d.box_xyxy, [128, 144, 192, 176], atol=0.1)


def test_dynamic_input_size_from_imgsz_metadata(tmp_path):
    out = yolov8_output([[100, 50, 20, 20]], [[0.9]], input_hw=(256, 256))
    path = constant_model(
        tmp_path / "dyn.onnx",
        [out],
        input_shape=["batch", 3, "height", "width"],
        metadata={"imgsz": "[256, 256]", "names": "{0: 'a'}"},
    )
    det = load_detector(path, tile="off")
    assert det.input_hw == (256, 256) and det.layout.name == "yolov8"
    with pytest.raises(ConfigError, match="fixed at 320x320"):
        load_detector(
            constant_model(tmp_path / "s.onnx", [yolov8_output([[1, 1, 1, 1]], [[1]])]),
            input_size=256,
        )


# ------------------------------------------------------------------ other families


def test_yolo_fastestv2_decode_and_stretch_unmapping(tmp_path):
    hw, n_cls = (352, 352), 4
    rows = _cells(*hw, strides=(16, 32))
    out = np.zeros((rows, 15 + n_cls), dtype=np.float32)
    gx, gy, a = 3, 2, 1
    cell = gy * 22 + gx
    out[cell, 4 * a : 4 * a + 4] = 0.5  # cx = (1 - 0.5 + 3) * 16 = 56; w = 1 * anchor_w
    out[cell, 12 + a] = 0.8
    out[cell, 15 + 2] = 0.9
    det = load_detector(constant_model(tmp_path / "f.onnx", [out], input_hw=hw), tile="off")
    assert det.layout.name == "yolo-fastestv2" and det.layout.preprocess.channels == "bgr"
    (d,) = det(black(176, 704))  # stretch: x scale 0.5, y scale 2
    aw, ah = FASTEST_ANCHORS[16][a]
    cx, cy = 56.0, 40.0
    expected = [(cx - aw / 2) * 2, (cy - ah / 2) / 2, (cx + aw / 2) * 2, (cy + ah / 2) / 2]
    assert d.class_id == 2 and d.score == pytest.approx(0.72, abs=1e-4)
    np.testing.assert_allclose(d.box_xyxy, expected, atol=1e-3)


def _one_hot_logits(bins):
    logits = np.full((4, 8), -30.0, dtype=np.float32)
    logits[np.arange(4), bins] = 30.0
    return logits.reshape(32)


def test_nanodet_pairs_outputs_by_shape_not_name(tmp_path):
    n_cls = 80
    shapes = {8: 1600, 16: 400, 32: 100}
    cls = {s: np.zeros((n, n_cls), np.float32) for s, n in shapes.items()}
    reg = {s: np.zeros((n, 32), np.float32) for s, n in shapes.items()}
    # stride 16 cell (gx 5, gy 7): centre (88, 120); sides l t r b = bins 1 2 3 4 x 16
    cls[16][7 * 20 + 5, 2] = 0.8
    reg[16][7 * 20 + 5] = _one_hot_logits([1, 2, 3, 4])
    # shuffled order and misleading names, as in the real 320 file
    outputs = [cls[8], reg[32], reg[8], cls[32], reg[16], cls[16]]
    names = ["cls_score0", "bbox_pred0", "cls_score1", "bbox_pred1", "cls_score2", "bbox_pred2"]
    det = load_detector(constant_model(tmp_path / "n.onnx", outputs, names=names), tile="off")
    assert det.layout.name == "nanodet" and det.settings.conf == 0.45  # family default
    (d,) = det(black(320, 320))
    assert d.label == "car" and d.score == pytest.approx(0.8, abs=1e-4)
    np.testing.assert_allclose(d.box_xyxy, [88 - 16, 120 - 32, 88 + 48, 120 + 64], atol=1e-2)


def test_nanodet_plus_single_output(tmp_path):
    n = _cells(320, 320, strides=(8, 16, 32, 64))
    out = np.zeros((1, n, 80 + 32), dtype=np.float32)
    out[0, 1600 + 400 + 0, 0] = 0.7  # stride 32, cell (0, 0): centre (0, 0) in NanoDet-Plus
    out[0, 1600 + 400 + 0, 80:] = _one_hot_logits([0, 0, 2, 1])
    det = load_detector(constant_model(tmp_path / "np.onnx", [out]), tile="off")
    assert det.layout.name == "nanodet-plus"
    (d,) = det(black(320, 320))
    np.testing.assert_allclose(d.box_xyxy, [0, 0, 64, 32], atol=1e-2)


# ------------------------------------------------------------------ real pixels, tiling


def test_letterbox_rgb_unmapping_to_the_pixel(tmp_path):
    det = load_detector(
        bright_box_model(tmp_path / "b.onnx", channel=0), tile="off", names=["red", "x"]
    )
    img = black(100, 200)
    img[20:60, 50:90] = (0, 0, 255)  # pure red in BGR: channel 0 of the RGB tensor
    (d,) = det(img)
    np.testing.assert_allclose(d.box_xyxy, [50, 20, 90, 60], atol=1.0)
    img_blue = black(100, 200)
    img_blue[20:60, 50:90] = (255, 0, 0)  # blue: not in channel 0 after BGR -> RGB
    assert det(img_blue) == []


def test_tiles_run_as_one_batch_and_merge(tmp_path):
    det = load_detector(bright_box_model(tmp_path / "b.onnx"), names=["bright", "x"])
    calls = count_session_runs(det)
    img = black(375, 1242)
    img[150:250, 1000:1100] = 255  # inside the last tile only
    tiles = det.crops_for((1242, 375))
    assert len(tiles) == 3 and tiles[0].x0 == 0 and tiles[-1].x1 == 1242
    assert all(a.x1 > b.x0 for a, b in zip(tiles, tiles[1:]))  # overlapping
    (d,) = det(img)
    assert calls == [(3, 3, 320, 320)]  # dynamic batch: the three tiles in one run
    np.testing.assert_allclose(d.box_xyxy, [1000, 150, 1100, 250], atol=1.5)


def test_object_cut_by_a_tile_edge_is_joined(tmp_path):
    det = load_detector(bright_box_model(tmp_path / "b.onnx"), names=["bright", "x"])
    tiles = det.crops_for((1242, 375))
    # spans the right edge of tile 0 and the left edge of tile 2, across tile 1's overlaps
    x0, x1 = tiles[0].x1 - 150, tiles[2].x0 + 150
    img = black(375, 1242)
    img[100:200, x0:x1] = 255
    (d,) = det(img)
    np.testing.assert_allclose(d.box_xyxy, [x0, 100, x1, 200], atol=1.5)


def test_tile_auto_only_for_far_aspect(tmp_path):
    det = load_detector(bright_box_model(tmp_path / "b.onnx"), names=["bright", "x"])
    assert det.crops_for((1242, 375)) and not det.crops_for((2048, 1536))
    off = load_detector(bright_box_model(tmp_path / "b2.onnx"), tile=False, names=["a", "b"])
    assert off.crops_for((1242, 375)) == []
    with pytest.raises(ConfigError, match="tile mode"):
        load_detector(bright_box_model(tmp_path / "b3.onnx"), tile="sometimes")
    forced = load_detector(
        bright_box_model(tmp_path / "b4.onnx"),
        tile=TileSettings("on", full_image=True),
        names=["a", "b"],
    )
    assert forced.crops_for((1242, 375))[-1].full


# ------------------------------------------------------------------ bad input


def test_not_an_onnx_file(tmp_path):
    bad = tmp_path / "model.onnx"
    bad.write_bytes(b"this is not a protobuf at all")
    with pytest.raises(DataError, match=r"model\.onnx: not a loadable ONNX model"):
        load_detector(bad)
    with pytest.raises(DataError, match="model file not found"):
        load_detector(tmp_path / "missing.onnx")


def test_model_without_image_input(tmp_path):
    x = helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, 10])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 10])
    path = save_model(
        tmp_path / "mlp.onnx", [helper.make_node("Relu", ["features"], ["y"])], [x], [y]
    )
    with pytest.raises(DataError, match=r"mlp\.onnx: no single image input.*features \[1, 10\]"):
        load_detector(path)


def test_outputs_matching_no_layout(tmp_path):
    path = constant_model(tmp_path / "odd.onnx", [np.zeros((1, 7, 13))])
    with pytest.raises(DataError, match=r"odd\.onnx: outputs \[out0 \[1, 7, 13\]\].*yolov8"):
        load_detector(path)
    good = constant_model(tmp_path / "v8.onnx", [yolov8_output([[1, 1, 1, 1]], [[1.0]])])
    with pytest.raises(ConfigError, match="layout 'yolov5' does not fit"):
        load_detector(good, layout="yolov5")
    with pytest.raises(ConfigError, match="layout 'ssd'"):
        load_detector(good, layout="ssd")
    assert load_detector(good, layout="yolo11", names=["a"]).layout.name == "yolov8"


def test_non_detect_task_and_bad_names(tmp_path):
    out = yolov8_output([[1, 1, 1, 1]], [[1.0] * 52])  # a pose model has 4 + 1 + 51 rows
    pose = constant_model(tmp_path / "pose.onnx", [out], metadata={"task": "pose"})
    with pytest.raises(DataError, match="task is 'pose'"):
        load_detector(pose)
    two = constant_model(tmp_path / "two.onnx", [yolov8_output([[1, 1, 1, 1]], [[1.0, 0.0]])])
    with pytest.raises(ConfigError, match="3 class names but the model has 2"):
        load_detector(two, names=["a", "b", "c"])
    names_file = tmp_path / "two.names"
    names_file.write_text("alpha\nbeta\n")
    assert load_detector(two).names == ("alpha", "beta")  # <model>.names beside the model
    with pytest.raises(ConfigError, match="unknown class 'gamma'"):
        load_detector(two, classes=["gamma"])
    with pytest.raises(ConfigError, match="conf 1.5"):
        load_detector(two, conf=1.5)


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((50, 60), np.uint8), r"grayscale image of shape \(50, 60\)"),
        (np.zeros((50, 60, 1), np.uint8), "grayscale"),
        (np.zeros((50, 60, 4), np.uint8), r"shape \(50, 60, 4\); expected a 3-channel BGR"),
        (np.zeros((0, 60, 3), np.uint8), "empty image"),
        (np.zeros((50, 60, 3), np.float32), "dtype float32; expected uint8"),
        ("image.png", "expected a numpy BGR image"),
    ],
)
def test_bad_images(tmp_path, image, message):
    det = load_detector(
        constant_model(tmp_path / "v8.onnx", [yolov8_output([[1, 1, 1, 1]], [[1]])])
    )
    with pytest.raises(DataError, match=message):
        det(image, source="frame.png")


def test_weights_listed_as_inputs_are_stripped(tmp_path):
    from lidarcam.detectors.batching import without_initializer_inputs

    path = constant_model(tmp_path / "v8.onnx", [yolov8_output([[160, 160, 64, 32]], [[0.9]])])
    assert without_initializer_inputs(path) is None  # nothing to strip
    model = onnx.load(str(path))
    init = model.graph.initializer[0]
    model.graph.input.append(helper.make_tensor_value_info(init.name, init.data_type, []))
    old = tmp_path / "old_export.onnx"
    onnx.save(model, str(old))
    assert without_initializer_inputs(old) is not None
    det = load_detector(old, tile="off", names=["a"])
    assert det.session.get_inputs()[0].name == "images" and len(det.session.get_inputs()) == 1
    assert len(det(black(320, 320))) == 1
