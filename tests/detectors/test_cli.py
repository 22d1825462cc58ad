"""``detect`` subcommand (through its own parser: wiring into lidarcam.cli is the lead's)."""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np

from lidarcam.detectors.cli import add_detect
from lidarcam.detectors.files import draw_detections


def _parse(argv):
    parser = argparse.ArgumentParser()
    add_detect(parser.add_subparsers())
    return parser.parse_args(argv)


def test_detect_writes_json_and_drawings_and_skips_bad_files(tmp_path, sample_kitti):
    image = sample_kitti / "image_2" / "000134.png"
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    args = _parse(["detect", str(image), str(bad), "--out", str(tmp_path / "out"), "--draw"])
    assert args.func(args) == 0
    report = json.loads((tmp_path / "out" / "detections.json").read_text())
    assert report["detector"]["layout"] == "yolox" and report["failed"] == 1
    good, broken = report["images"]
    assert good["width"] == 1224 and good["error"] is None and len(good["detections"]) >= 5
    assert set(good["detections"][0]) == {"box_xyxy", "score", "class_id", "label"}
    assert "cannot decode image" in broken["error"]
    drawn = cv2.imread(str(tmp_path / "out" / "000134_detections.png"))
    assert drawn.shape == (370, 1224, 3)


def test_draw_detections_leaves_input_untouched():
    from lidarcam.detectors import Detection

    img = np.zeros((50, 80, 3), np.uint8)
    out = draw_detections(img, [Detection((10, 10, 40, 30), 0.9, 2, "car")])
    assert img.sum() == 0 and out[10:31, 10].any()


def test_fuse_keeps_road_classes_and_merges_cyclists_unless_all():
    from lidarcam.fusion.cli import add_box_source, detector_from_args

    parser = argparse.ArgumentParser()
    add_box_source(parser)
    road = detector_from_args(parser.parse_args(["--model", "default"]))
    kept = sorted(road.names[c] for c in road.settings.classes)
    assert kept == ["bicycle", "bus", "car", "motorbike", "person", "truck"]
    assert road.settings.cyclists
    everything = detector_from_args(parser.parse_args(["--model", "default", "--classes", "all"]))
    assert everything.settings.classes is None
    cars = detector_from_args(parser.parse_args(["--model", "default", "--classes", "car"]))
    assert [cars.names[c] for c in cars.settings.classes] == ["car"]
