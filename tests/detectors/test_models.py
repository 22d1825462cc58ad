"""The real models on KITTI frames: the bundled default (always) and ../shared's (skipped
without it). Thresholds sit well below what the models measured on these frames."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.datasets.kitti import KittiObject
from lidarcam.detectors import DEFAULT_MODEL, load_detector, match_to_labels


@pytest.fixture(scope="module")
def default_detector():
    return load_detector("default")


def test_bundled_default_model(default_detector):
    det = default_detector
    assert DEFAULT_MODEL.is_file() and det.path == DEFAULT_MODEL
    assert (DEFAULT_MODEL.parent / "ATTRIBUTION.md").is_file()
    assert det.layout.name == "yolox" and det.input_hw == (416, 416)
    assert len(det.names) == 80 and det.names[:3] == ("person", "bicycle", "car")
    assert det.settings.conf == 0.55 and len(det.crops_for((1242, 375))) == 3
    assert det.batch_mode == "batch"  # the fixed batch-1 file, rewritten in memory
    assert load_detector("nanodet_m_320").layout.name == "nanodet"  # the previous default
    json.dumps(det.describe())


def test_bundled_default_on_kitti_sample(default_detector, sample_kitti):
    kitti = KittiObject(sample_kitti)
    image = kitti.image("000134")
    dets = default_detector(image)
    assert dets and all(0 <= d.box_xyxy[0] <= d.box_xyxy[2] <= image.shape[1] for d in dets)
    assert all(0 <= d.box_xyxy[1] <= d.box_xyxy[3] <= image.shape[0] for d in dets)
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)
    result = match_to_labels(dets, kitti.labels("000134"))
    assert result.tp >= 4 and result.fp <= 2  # measured: 6 tp, 0 fp (5 of 11 people)
    # the near pedestrian (563..595 px) is found with a tight box
    ped = next(i for i, lab in enumerate(kitti.labels("000134")) if lab.box_xyxy[0] == 562.59)
    assert result.label_status[ped] == "tp" and result.label_iou[ped] > 0.6
    assert default_detector(np.ascontiguousarray(image[:, ::-1]))  # any valid BGR image works


SHARED_LAYOUTS = {
    "nanodet_m_416.onnx": "nanodet",
    "nanodet_m_320.onnx": "nanodet",
    "yolo_fastestv2_352.onnx": "yolo-fastestv2",
    "yolox_nano_416.onnx": "yolox",
    "picodet_s_320_coco_esnet.onnx": "picodet",
    "picodet_s_416_coco_esnet.onnx": "picodet",
    "picodet_xs_320_coco_lcnet.onnx": "picodet",
    "picodet_xs_416_coco_lcnet.onnx": "picodet",
    "fastestdet_352.onnx": "fastestdet",
}


@pytest.mark.parametrize("name", sorted(SHARED_LAYOUTS))
def test_shared_models_find_the_pedestrian(name):
    model = shared_path("models", name)
    kitti = KittiObject(shared_path("data", "kitti_object", "training"))
    det = load_detector(model)
    assert det.layout.name == SHARED_LAYOUTS[name]
    result = match_to_labels(det(kitti.image("000000")), kitti.labels("000000"))
    assert result.label_status[0] == "tp" and result.label_iou[0] > 0.75  # measured 0.85-0.89
    assert result.fp <= 2


@pytest.mark.parametrize("name", ["yolox_nano_416.onnx", "picodet_s_320_coco_esnet.onnx"])
def test_batched_tiles_give_the_one_by_one_detections(name):
    model = shared_path("models", name)
    image = KittiObject(shared_path("data", "kitti_object", "training")).image("000001")
    batched = load_detector(model, tile="on", conf=0.2)
    assert batched.batch_mode == "batch"
    one_by_one = load_detector(model, tile="on", conf=0.2, batch_mode="sequential")
    a, b = batched(image), one_by_one(image)
    assert len(a) == len(b) > 3 and [d.label for d in a] == [d.label for d in b]
    np.testing.assert_allclose([d.box_xyxy for d in a], [d.box_xyxy for d in b], atol=1e-3)
    np.testing.assert_allclose([d.score for d in a], [d.score for d in b], atol=1e-5)
