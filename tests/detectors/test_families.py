"""YOLOX, PP-PicoDet and FastestDet layouts on tiny constant-output ONNX models: recognition
from the output shapes, decoding, score thresholds, NMS, and the exact map back to image
pixels through each family's pre-processing."""

from __future__ import annotations

import math

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
from onnx_models import _cells, constant_model  # noqa: E402

from lidarcam.detectors import load_detector  # noqa: E402
from lidarcam.detectors.layouts import identify_layout  # noqa: E402
from lidarcam.detectors.preprocess import PICODET, YOLOX, letterbox_geometry, preprocess  # noqa: E402
from lidarcam.errors import DataError  # noqa: E402


def black(h, w):
    return np.zeros((h, w, 3), dtype=np.uint8)


def _one_hot_logits(bins):
    logits = np.full((4, 8), -30.0, dtype=np.float32)
    logits[np.arange(4), bins] = 30.0
    return logits.reshape(32)


# ------------------------------------------------------------------ YOLOX


def yolox_output(rows_by_cell, num_classes=3, input_hw=(416, 416)):
    out = np.zeros((1, _cells(*input_hw), 5 + num_classes), dtype=np.float32)
    for cell, row in rows_by_cell.items():
        out[0, cell] = row
    return out


def test_yolox_decode_threshold_nms_and_top_left_letterbox(tmp_path):
    cell16 = 52 * 52 + 7 * 26 + 5  # stride 16, gx 5, gy 7
    row = [0.5, 0.25, math.log(2), math.log(3), 0.9, 0.0, 0.8, 0.0]  # score 0.72, class 1
    dup = [-0.45, 0.25, math.log(2), math.log(3), 0.8, 0.0, 0.8, 0.0]  # 0.64, NMS drops it
    low = [0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0]  # 0.25 < conf
    out = yolox_output({cell16: row, cell16 + 1: dup, 3: low})
    det = load_detector(constant_model(tmp_path / "x.onnx", [out], input_hw=(416, 416)), tile="off")
    assert det.layout.name == "yolox" and det.layout.num_classes == 3
    assert det.layout.preprocess == YOLOX and det.batch_mode == "concurrent"
    # 832 x 416 image: r = 0.5, the 416 x 208 image at the TOP-LEFT (no pad above it)
    (d,) = det(black(416, 832))
    assert d.class_id == 1 and d.score == pytest.approx(0.72, abs=1e-4)
    cx, cy, w, h = (0.5 + 5) * 16, (0.25 + 7) * 16, 2 * 16, 3 * 16
    expected = np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]) / 0.5
    np.testing.assert_allclose(d.box_xyxy, expected, atol=1e-3)
    assert len(load_detector(det.path, tile="off", conf=0.2)(black(416, 832))) == 2


def test_yolox_preprocessing_is_raw_bgr_pasted_top_left():
    img = black(375, 1242)
    img[:, :] = (10, 20, 30)  # B G R
    tensor, image_map = preprocess(img, (416, 416), YOLOX)
    new_h, new_w, top, left = letterbox_geometry((375, 1242), (416, 416), "top-left")
    assert (top, left) == (0, 0) and new_w == int(1242 * 416 / 1242) and new_h == 125
    assert tensor[:, 0, 0].tolist() == [10, 20, 30]  # BGR, 0..255, no mean/std
    assert np.all(tensor[:, new_h:, :] == 114) and np.all(tensor[:, :new_h, :] != 114)
    assert (image_map.pad_x, image_map.pad_y) == (0.0, 0.0)
    np.testing.assert_allclose(
        image_map.boxes_to_image([[0, 0, new_w, new_h]]), [[0, 0, 1242, 375]]
    )


# ------------------------------------------------------------------ PP-PicoDet


def picodet_outputs(num_classes=80, input_hw=(320, 320)):
    n = [_cells(*input_hw, strides=(s,)) for s in (8, 16, 32, 64)]
    cls = [np.zeros((1, k, num_classes), np.float32) for k in n]
    reg = [np.zeros((1, k, 32), np.float32) for k in n]
    return cls, reg


def test_picodet_four_strides_centre_offset_and_stretch(tmp_path):
    cls, reg = picodet_outputs()
    cell = 2 * 5 + 1  # stride 64 (5 x 5 grid), gx 1, gy 2: centre (96, 160)
    cls[3][0, cell, 2] = 0.7
    reg[3][0, cell] = _one_hot_logits([1, 1, 2, 0])  # l t r b = 64 64 128 0
    cls[0][0, 0, 0] = 0.2  # below the default threshold
    det = load_detector(constant_model(tmp_path / "p.onnx", cls + reg), tile="off")
    assert det.layout.name == "picodet" and det.layout.preprocess == PICODET
    assert det.layout.output_roles == ((0, 4), (1, 5), (2, 6), (3, 7))
    (d,) = det(black(160, 640))  # stretch: x scale 0.5, y scale 2
    assert d.label == "car" and d.score == pytest.approx(0.7, abs=1e-4)
    np.testing.assert_allclose(d.box_xyxy, [32 * 2, 96 / 2, 224 * 2, 160 / 2], atol=1e-2)


def test_picodet_preprocessing_rgb_imagenet():
    img = black(320, 320)
    img[:, :] = (0, 0, 255)  # pure red (BGR)
    tensor, _ = preprocess(img, (320, 320), PICODET)
    expected = [(1 - 0.485) / 0.229, (0 - 0.456) / 0.224, (0 - 0.406) / 0.225]
    np.testing.assert_allclose(tensor[:, 5, 5], expected, rtol=1e-5)


def test_picodet_and_nanodet_outputs_are_told_apart():
    nanodet = [(1600, 80), (400, 80), (100, 80), (1600, 32), (400, 32), (100, 32)]
    picodet = [(1, 1600, 80), (1, 400, 80), (1, 100, 80), (1, 25, 80)]
    picodet += [(1, 1600, 32), (1, 400, 32), (1, 100, 32), (1, 25, 32)]
    assert identify_layout(nanodet, (320, 320)).name == "nanodet"
    assert identify_layout(picodet, (320, 320)).name == "picodet"
    # C == 32: the names say which output of a stride holds the scores
    tie = [(1, n, 32) for n in (1600, 400, 100, 25)] * 2
    names = [f"cls_score{i}" for i in range(4)] + [f"bbox_pred{i}" for i in range(4)]
    lay = identify_layout(tie, (320, 320), names)
    assert lay.name == "picodet" and lay.output_roles[0] == (0, 4)


# ------------------------------------------------------------------ FastestDet


def test_fastestdet_grid_decode_power_score_and_stretch(tmp_path):
    out = np.zeros((1, 5 + 3, 22, 22), dtype=np.float32)
    gx, gy = 4, 10
    logit = lambda p: math.log(p / (1 - p))  # noqa: E731
    out[0, :5, gy, gx] = [0.8, math.atanh(0.5), 0.0, logit(0.25), logit(0.25)]
    out[0, 5 + 1, gy, gx] = 0.5
    out[0, :, 0, 0] = [0.3, 0, 0, 0, 0, 0.3, 0, 0]  # 0.3^0.6 * 0.3^0.4 = 0.3 < 0.35
    path = constant_model(tmp_path / "fd.onnx", [out], input_hw=(352, 352))
    det = load_detector(path, conf=0.35, tile="off")
    assert det.layout.name == "fastestdet" and det.layout.num_classes == 3
    assert det.layout.preprocess.channels == "bgr"
    (d,) = det(black(176, 704))  # stretch: x scale 0.5, y scale 2
    cx, cy, w, h = (gx + 0.5) / 22 * 352, gy / 22 * 352, 0.25 * 352, 0.25 * 352
    assert d.class_id == 1 and d.score == pytest.approx(0.8**0.6 * 0.5**0.4, abs=1e-4)
    expected = [(cx - w / 2) * 2, (cy - h / 2) / 2, (cx + w / 2) * 2, (cy + h / 2) / 2]
    np.testing.assert_allclose(d.box_xyxy, expected, atol=1e-3)


# ------------------------------------------------------------------ no layout


def test_unknown_outputs_name_shapes_and_known_layouts(tmp_path):
    path = constant_model(tmp_path / "odd.onnx", [np.zeros((1, 85, 21, 22))], input_hw=(352, 352))
    with pytest.raises(DataError, match=r"odd\.onnx: outputs \[out0 \[1, 85, 21, 22\]\]") as err:
        load_detector(path)
    for known in ("yolox", "fastestdet", "picodet", "nanodet", "yolov8"):
        assert known in str(err.value)
