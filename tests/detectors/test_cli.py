"""The ``detect`` subcommand, through a parser of its own: JSON, drawings, a bad file skipped."""

from __future__ import annotations

import argparse
import json

import cv2
import pytest

from lidarcam.detectors.cli import add_detect
from lidarcam.errors import ConfigError, LidarcamError


def _parse(argv):
    parser = argparse.ArgumentParser()
    add_detect(parser.add_subparsers())
    return parser.parse_args(argv)


def test_detect_writes_json_and_drawings_and_skips_bad_files(tmp_path, sample_kitti):
    image = sample_kitti / "image_2" / "000134.png"
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    args = _parse(["detect", str(image), str(bad), "--out", str(tmp_path / "out"), "--draw"])
    assert args.func(args) == 1  # some images skipped
    report = json.loads((tmp_path / "out" / "detections.json").read_text())
    assert report["detector"]["layout"] == "yolox" and report["failed"] == 1
    good, broken = report["images"]
    assert good["width"] == 1224 and good["error"] is None and len(good["detections"]) >= 5
    assert set(good["detections"][0]) == {"box_xyxy", "score", "class_id", "label"}
    assert "cannot decode image" in broken["error"]
    drawn = cv2.imread(str(tmp_path / "out" / "000134_detections.png"))
    assert drawn.shape == (370, 1224, 3)


def test_detect_out_is_put_in_place_whole(tmp_path, sample_kitti):
    """The previous detections move to OUT.prev; a run that fails (no such model) leaves OUT
    as it was; an --out that is a file is refused before the model is loaded."""
    image = sample_kitti / "image_2" / "000134.png"
    out = tmp_path / "out"
    args = _parse(["detect", str(image), "--out", str(out)])
    assert args.func(args) == 0
    before = (out / "detections.json").read_bytes()
    assert args.func(args) == 0
    assert (tmp_path / "out.prev" / "detections.json").read_bytes() == before
    bad = _parse(["detect", str(image), "--out", str(out), "--model", str(tmp_path / "no.onnx")])
    with pytest.raises(LidarcamError):
        bad.func(bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "out.prev"]
    args = _parse(["detect", str(image), "--out", str(out / "detections.json")])
    with pytest.raises(ConfigError, match="detections.json: exists and is a file"):
        args.func(args)


def test_detect_an_unexpected_exception_of_one_image_is_its_error(
    tmp_path, sample_kitti, monkeypatch
):
    """Not only a LidarcamError: any exception inside the detector for one image is that
    image's error; the other images still run."""
    import lidarcam.detectors.cli as cli
    from lidarcam.detectors.detection import Detection

    class Flaky:
        def __call__(self, image, source=None):
            if source.endswith("000134.png"):
                raise ZeroDivisionError("division by zero")
            return [Detection((1.0, 2.0, 30.0, 40.0), 0.9, 2, "car")]

        def describe(self):
            return {"layout": "fake"}

    monkeypatch.setattr(cli, "detector_from_args", lambda args: Flaky())
    bad, good = (sample_kitti / "image_2" / name for name in ("000134.png", "000114.png"))
    args = _parse(["detect", str(bad), str(good), "--out", str(tmp_path / "out")])
    assert args.func(args) == 1
    report = json.loads((tmp_path / "out" / "detections.json").read_text())
    first, second = report["images"]
    assert report["failed"] == 1
    assert first["error"] == f"{bad}: ZeroDivisionError: division by zero"
    assert second["error"] is None and second["detections"][0]["label"] == "car"
