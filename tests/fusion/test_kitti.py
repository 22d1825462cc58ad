"""Fusion on KITTI object frames: label boxes, detectors or lists as the boxes, missing files,
the frame's report and files."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from conftest import SAMPLES

from lidarcam.datasets.kitti import KittiObject, parse_label_line
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion import (
    Box,
    check_frame,
    fuse_kitti_frame,
    label_boxes,
    write_frame_outputs,
)
from lidarcam.fusion.kitti import DetectorSpec, fuse_kitti_frames


@pytest.fixture(scope="module")
def dataset():
    return KittiObject(SAMPLES / "kitti")


@pytest.fixture(scope="module")
def fused(dataset):
    return fuse_kitti_frame(dataset, "000134")


def test_label_boxes_skip_dontcare():
    labels = [
        parse_label_line("Car 0.00 0 -1.5 100 120 200 180 1.5 1.6 3.9 1.0 1.7 12.0 -1.5"),
        parse_label_line("DontCare -1 -1 -10 300 100 320 120 -1 -1 -1 -1000 -1000 -1000 -10"),
    ]
    assert label_boxes(labels) == [Box((100.0, 120.0, 200.0, 180.0), "Car", 1.0)]


def test_label_boxes_frame(fused):
    assert fused.frame == "000134" and len(fused.labels) >= len(fused.result.objects) == 15
    assert fused.image.shape[2] == 3 and fused.points_velo.shape[1] == 4
    car = fused.result.objects[0]  # label: a Car 11.07 m to the nearest point of its box
    assert car.label == "Car" and car.distance_m == pytest.approx(11.07, abs=0.35)
    report = fused.to_json()
    assert report["frame"] == "000134" and report["frame_of_reference"] == "cam0_rect"
    assert report == fused.result.to_json("000134", "cam0_rect")


def test_a_detector_or_a_list_gives_the_same_as_the_labels(dataset, fused):
    boxes = label_boxes(fused.labels)
    from_list = fuse_kitti_frame(dataset, "000134", boxes)
    from_detector = fuse_kitti_frame(dataset, "000134", lambda image: boxes)
    assert from_list.labels is None
    assert from_list.to_json() == from_detector.to_json() == fused.to_json()


def test_bad_boxes_and_missing_files(dataset, tmp_path):
    with pytest.raises(ConfigError, match="boxes must be 'labels', a detector or a list"):
        fuse_kitti_frame(dataset, "000134", "detections.txt")
    with pytest.raises(DataError, match=r"999999\.txt: missing for frame 999999"):
        fuse_kitti_frame(dataset, "999999")
    shutil.copytree(SAMPLES / "kitti" / "training", tmp_path / "training")
    (tmp_path / "training" / "label_2" / "000134.txt").unlink()
    partial = KittiObject(tmp_path)
    check_frame(partial, "000134")  # the labels are not needed
    with pytest.raises(DataError, match=r"label_2/000134\.txt: missing for frame 000134"):
        check_frame(partial, "000134", need_labels=True)
    (tmp_path / "training" / "velodyne" / "000134.bin").unlink()
    with pytest.raises(DataError, match=r"velodyne/000134\.bin: missing for frame 000134"):
        check_frame(partial, "000134")


def test_write_frame_outputs(fused, tmp_path):
    json_path, png_path = write_frame_outputs(fused, tmp_path)
    assert json.loads(json_path.read_text()) == fused.to_json()
    assert png_path.name == "000134_fusion.png" and png_path.stat().st_size > 10000
    assert not np.isnan([o["distance_m"] or 0 for o in fused.to_json()["objects"]]).any()


def test_many_frames_a_bad_one_reported_the_rest_fused(tmp_path):
    frames = ["000134", "999999", "000114"]
    results = fuse_kitti_frames(SAMPLES / "kitti", frames, out_dir=tmp_path, jobs=1)
    assert [r.item for r in results] == frames and [r.ok for r in results] == [True, False, True]
    assert "calib/999999.txt: missing for frame 999999" in results[1].error
    report = results[0].value["report"]
    assert report == json.loads((tmp_path / "000134.json").read_text())
    assert results[2].value["png"] == str(tmp_path / "000114_fusion.png")
    assert not (tmp_path / "999999.json").exists()
    no_files = fuse_kitti_frames(SAMPLES / "kitti", ["000134"], jobs=1)[0].value
    assert no_files["json"] is None and no_files["report"] == report
    with pytest.raises(DataError, match=r"nope\.json: box file not found"):
        fuse_kitti_frames(SAMPLES / "kitti", frames, boxes=tmp_path / "nope.json")


def test_a_box_file_frame_without_its_entry_fails_alone(tmp_path, dataset):
    boxes = [
        {"box_xyxy": list(b.box_xyxy), "label": b.label}
        for b in label_boxes(dataset.labels("000134"))
    ]
    path = tmp_path / "detections.json"
    path.write_text(json.dumps({"images": [{"image": "000134.png", "detections": boxes}]}))
    ok, missing = fuse_kitti_frames(SAMPLES / "kitti", ["000134", "000114"], str(path), jobs=1)
    assert len(ok.value["report"]["objects"]) == 15
    assert "no detections for image 000114.png" in missing.error


def test_detector_spec_pickles_and_loads_once_per_process(monkeypatch):
    import pickle

    import lidarcam.detectors

    calls = []

    def fake_load(model, **options):
        calls.append((model, options))
        return lambda image, **kw: [Box((0.0, 0.0, 10.0, 10.0), "car", 0.5)]

    monkeypatch.setattr(lidarcam.detectors, "load_detector", fake_load)
    spec = DetectorSpec.of("m.onnx", classes=["car", "person"], iou=0.5)
    assert pickle.loads(pickle.dumps(spec)) == spec and hash(spec) == hash(
        DetectorSpec.of("m.onnx", iou=0.5, classes=["car", "person"])
    )
    image = np.zeros((4, 4, 3), np.uint8)
    assert spec(image) == spec(image) == [Box((0.0, 0.0, 10.0, 10.0), "car", 0.5)]
    assert calls == [("m.onnx", {"classes": ["car", "person"], "iou": 0.5})]
    assert spec.describe() == {"model": "m.onnx"}  # the fake has no describe()
