"""The files of one fused frame: the report and the figure, with the given names."""

from __future__ import annotations

import json

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.fusion import FusionSettings, fuse_boxes, write_fusion_outputs

CAMERA = CameraModel.pinhole([[50, 0, 32], [0, 50, 24], [0, 0, 1]], 64, 48)


def test_writes_json_and_png(tmp_path, rng):
    points = np.column_stack([rng.uniform(-1, 1, 300), rng.uniform(-1, 1, 300), np.full(300, 5)])
    settings = FusionSettings(remove_ground=False)  # a wall facing the camera
    result = fuse_boxes(points, [(20, 14, 44, 34, "car")], CAMERA, np.eye(4), settings=settings)
    image = np.full((48, 64, 3), 200, np.uint8)
    json_path, png_path = write_fusion_outputs(tmp_path / "o", "f7", "camera", image, result)
    assert (json_path.name, png_path.name) == ("f7.json", "f7_fusion.png")
    report = json.loads(json_path.read_text())
    assert report == result.to_json("f7", "camera")
    assert report["objects"][0]["n_points"] > 0
    assert png_path.stat().st_size > 100
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["f7.json", "f7_fusion.png"]
