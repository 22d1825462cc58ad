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
