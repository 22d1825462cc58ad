"""The ``detect`` subcommand, through a parser of its own: JSON, drawings, a bad file skipped."""

from __future__ import annotations

import argparse
import json

import cv2

from lidarcam.detectors.cli import add_detect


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
